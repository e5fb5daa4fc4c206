"""Frame rotations and angle wrapping: the one implementation every room uses."""

from __future__ import annotations

import numpy as np

from hybrid.core.geometry import to_frame, to_world, wrap_angle


def test_a_vector_along_the_heading_points_forward_in_its_frame():
    heading = np.array([0.0, np.pi / 2, np.pi, -np.pi / 4])
    cos, sin = np.cos(heading), np.sin(heading)
    along = np.stack([cos, sin], axis=-1)
    left = np.stack([-sin, cos], axis=-1)
    np.testing.assert_allclose(to_frame(along, cos, sin), [[1.0, 0.0]] * 4, atol=1e-12)
    np.testing.assert_allclose(to_frame(left, cos, sin), [[0.0, 1.0]] * 4, atol=1e-12)


def test_to_world_inverts_to_frame_for_any_trailing_shape():
    rng = np.random.default_rng(0)
    heading = rng.uniform(-np.pi, np.pi, 5)
    cos, sin = np.cos(heading), np.sin(heading)
    for shape in ((5, 2), (5, 7, 2), (5, 3, 4, 2)):
        vectors = rng.normal(size=shape)
        local = to_frame(vectors, cos, sin)
        assert local.shape == shape
        np.testing.assert_allclose(to_world(local, cos, sin), vectors, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(local, axis=-1), np.linalg.norm(vectors, axis=-1), atol=1e-12)


def test_wrap_angle_lands_in_minus_pi_to_pi():
    angles = np.array([0.0, np.pi / 2, 3 * np.pi / 2, -3 * np.pi / 2, 5 * np.pi, -np.pi])
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(wrapped[:4], [0.0, np.pi / 2, -np.pi / 2, np.pi / 2], atol=1e-12)
