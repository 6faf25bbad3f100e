"""edgegrasp.synth"""
