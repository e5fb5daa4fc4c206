import numpy as np
import pytest

from hybrid.data.geometry import (
    distance_to_boundaries,
    points_in_drivable_area,
    project_to_polylines,
    resample_polylines,
)
from hybrid.data.scene import DrivableArea, Lanes

UNIT_SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
# a "U" opening upwards: the notch 1 < x < 2, y > 1 is outside
CONCAVE_U = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], float)


def test_unit_square_inside_and_outside():
    area = DrivableArea.from_polygons([UNIT_SQUARE])
    points = np.array([[0.5, 0.5], [0.1, 0.9], [1.5, 0.5], [-0.1, 0.5], [0.5, 1.2], [0.5, -0.01]])
    np.testing.assert_array_equal(points_in_drivable_area(points, area), [1, 1, 0, 0, 0, 0])


def test_concave_polygon_notch_is_outside():
    area = DrivableArea.from_polygons([CONCAVE_U])
    points = np.array([[0.5, 2.5], [2.5, 2.5], [1.5, 2.5], [1.5, 0.5], [1.5, 1.5], [3.5, 0.5]])
    np.testing.assert_array_equal(points_in_drivable_area(points, area), [1, 1, 0, 1, 0, 0])


def test_padded_polygon_matches_unpadded_and_union_of_polygons():
    far_square = UNIT_SQUARE + 10.0
    padded = DrivableArea.from_polygons([UNIT_SQUARE, CONCAVE_U + np.array([5.0, 0.0])])
    assert padded.vertices.shape == (2, 8, 2)
    # the square is padded with 4 copies of its last vertex (0, 1): zero-length edges
    np.testing.assert_array_equal(padded.vertices[0, 4:], np.tile([0.0, 1.0], (4, 1)))
    points = np.array([[0.5, 0.5], [0.5, 1.0001], [5.5, 2.5], [6.5, 2.5], [10.5, 10.5], [-0.5, 1.0]])
    np.testing.assert_array_equal(points_in_drivable_area(points, padded), [1, 0, 1, 0, 0, 0])
    alone = DrivableArea.from_polygons([far_square])
    assert points_in_drivable_area(np.array([10.5, 10.5]), alone).item()


def test_points_in_drivable_area_keeps_leading_shape():
    area = DrivableArea.from_polygons([UNIT_SQUARE])
    grid = np.full((3, 4, 5, 2), 0.5)
    grid[1, 2, 3] = [2.0, 2.0]
    inside = points_in_drivable_area(grid, area)
    assert inside.shape == (3, 4, 5)
    assert inside.sum() == 3 * 4 * 5 - 1 and not inside[1, 2, 3]


def _every_edge_parity(points: np.ndarray, area: DrivableArea) -> np.ndarray:
    """The even-odd test over every edge of every polygon, without any pruning: the reference."""
    start = area.vertices.astype(np.float64)
    end = np.roll(start, -1, axis=1)
    px, py = points[:, None, None, 0], points[:, None, None, 1]
    x1, y1, x2, y2 = start[..., 0], start[..., 1], end[..., 0], end[..., 1]
    dy = y2 - y1
    slope = np.divide(x2 - x1, dy, out=np.zeros_like(dy), where=dy != 0)
    crossings = ((y1 > py) != (y2 > py)) & (px < x1 + (py - y1) * slope)
    return (crossings.sum(axis=2) % 2).any(axis=1)


def test_banded_drivable_area_test_counts_the_crossings_of_every_edge():
    rng = np.random.default_rng(0)
    polygons = [UNIT_SQUARE * 7 + rng.uniform(-20, 20, 2), CONCAVE_U * 3 + rng.uniform(-20, 20, 2)]
    for _ in range(60):  # star-shaped polygons of 3 to 12 vertices: convex and concave, some overlapping
        angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 13)))
        radii = rng.uniform(0.5, 6.0, angles.size)
        polygons.append(rng.uniform(-25, 25, 2) + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1))
    area = DrivableArea.from_polygons(polygons)
    vertices = np.concatenate(polygons)
    points = np.concatenate(
        [
            rng.uniform(-32, 32, (5000, 2)),
            vertices,  # on the vertices: rays through them, the ties of the half-open straddle test
            np.stack([rng.uniform(-32, 32, vertices.shape[0]), vertices[:, 1]], axis=1),
            [[np.nan, 0.0], [0.0, np.nan], [np.inf, 1.0], [-np.inf, 1.0]],
        ]
    )
    np.testing.assert_array_equal(points_in_drivable_area(points, area), _every_edge_parity(points, area))


def test_project_to_polylines_hand_computed():
    polylines = np.array(
        [
            [[0.0, 0.0], [10.0, 0.0], [10.0, 0.0]],  # along x, with a padded last point
            [[0.0, 0.0], [0.0, 5.0], [5.0, 5.0]],  # up then right
        ]
    )
    points = np.array([[1.0, 2.0], [12.0, 1.0], [2.0, 6.0]])
    distance, projected, heading = project_to_polylines(points, polylines)
    np.testing.assert_allclose(distance[:, 0], [2.0, np.hypot(2.0, 1.0), 6.0])
    np.testing.assert_allclose(projected[:, 0], [[1.0, 0.0], [10.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(heading[:, 0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(distance[:, 1], [1.0, np.hypot(7.0, 4.0), 1.0])
    np.testing.assert_allclose(projected[:, 1], [[0.0, 2.0], [5.0, 5.0], [2.0, 5.0]])
    np.testing.assert_allclose(heading[:, 1], [np.pi / 2, 0.0, 0.0])


def test_project_to_polylines_rejects_bad_shapes():
    with pytest.raises(ValueError, match="polylines"):
        project_to_polylines(np.zeros((1, 2)), np.zeros((1, 1, 2)))
    with pytest.raises(ValueError, match="points"):
        project_to_polylines(np.zeros((1, 3)), np.zeros((1, 2, 2)))


def _straight_lanes(num_steps: int = 3) -> Lanes:
    center = np.stack([np.linspace(0, 10, 5), np.zeros(5)], axis=1)[None].astype(np.float32)
    return Lanes(
        centerline=center,
        left_boundary=center + np.array([0.0, 1.5], np.float32),
        right_boundary=center - np.array([0.0, 1.5], np.float32),
        turn_direction=np.zeros(1, np.int8),
        is_intersection=np.zeros(1, bool),
        traffic_light=np.zeros((1, num_steps), np.int8),
        predecessors=np.full((1, 1), -1, np.int32),
        successors=np.full((1, 1), -1, np.int32),
        left_neighbor=np.full(1, -1, np.int32),
        right_neighbor=np.full(1, -1, np.int32),
    )


def test_distance_to_boundaries():
    lanes = _straight_lanes()
    points = np.array([[5.0, 0.0], [5.0, 1.0], [5.0, -4.0], [13.0, 1.5]])
    np.testing.assert_allclose(distance_to_boundaries(points, lanes), [1.5, 0.5, 2.5, 3.0])
    assert np.isinf(distance_to_boundaries(points, Lanes.empty(3))).all()


def test_resampling_spaces_points_evenly_and_keeps_the_ends():
    corner = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 4.0]])  # an L with a repeated point
    short = np.array([[1.0, 1.0], [1.0, 2.0]])
    resampled = resample_polylines([corner, short], 9)
    steps = np.linalg.norm(np.diff(resampled, axis=1), axis=-1)
    np.testing.assert_allclose(steps[0], 1.0, atol=1e-6)
    np.testing.assert_allclose(steps[1], 0.125, atol=1e-6)
    np.testing.assert_allclose(resampled[:, [0, -1]], [[corner[0], corner[-1]], [short[0], short[-1]]])
