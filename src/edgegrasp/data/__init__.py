"""edgegrasp.data"""
