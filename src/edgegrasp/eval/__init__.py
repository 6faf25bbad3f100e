"""edgegrasp.eval"""
