"""The ground floor every other room builds on: hand-off types, geometry, errors, checks, files, hashing.

It imports nothing else of `hybrid`, so any room may import it and none of its changes ripple upward
(`tests/test_layers.py` holds the package to its layers).
"""
