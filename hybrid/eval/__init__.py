"""Predictions, metrics and the non-learned baselines, computed the same way for every predictor."""
