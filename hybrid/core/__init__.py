"""The ground floor every other room builds on: hand-off types, geometry, errors, config checks, the registry
class of the ablation axes, files, hashing and the console's progress bars. It imports nothing else of `hybrid`,
so any room may import it and no change above it reaches it (`tests/test_layers.py` holds the package to its
floors)."""
