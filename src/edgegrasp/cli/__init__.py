"""edgegrasp.cli"""
