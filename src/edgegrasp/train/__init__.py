"""edgegrasp.train"""
