"""edgegrasp.utils"""
