"""Angles and agent frames, written once: every room rotates into and out of an agent's frame the same way."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def to_frame(vectors: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """World vectors `[N, ..., 2]` rotated into the frames of headings with (cos, sin) `[N]`: x along the
    heading, y to its left. Callers pass the cosines and sines they already computed for other features."""
    shape = (-1,) + (1,) * (vectors.ndim - 2)
    cos, sin = cos.reshape(shape), sin.reshape(shape)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos * x + sin * y, -sin * x + cos * y], axis=-1)


def to_world(vectors: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """The inverse of `to_frame`: frame vectors `[N, ..., 2]` rotated back into the world frame."""
    shape = (-1,) + (1,) * (vectors.ndim - 2)
    cos, sin = cos.reshape(shape), sin.reshape(shape)
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack([cos * x - sin * y, sin * x + cos * y], axis=-1)
