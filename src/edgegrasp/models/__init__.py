"""edgegrasp.models"""
