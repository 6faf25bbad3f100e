"""edgegrasp.labels"""
