"""Vectorised map geometry shared by every consumer: drivable-area tests, polyline projection and resampling.

All functions take world-frame numpy arrays and broadcast over points, polygons and polylines,
so that metrics (DAC), calibration, lane-following baselines and sub-scene extraction never
loop over agents.
"""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import DrivableArea, Lanes

_POINT_CHUNK = 4096  # points per block, bounds the [chunk, edges] temporaries to a few MB
_BAND_POINTS = 256  # points per band of the drivable-area test: narrow bands meet few edges
NUM_LANE_POINTS = 20  # P of the real-data loaders' lanes, the same as the synthetic generator's: one lane shape


def points_in_drivable_area(points: np.ndarray, area: DrivableArea) -> np.ndarray:
    """Whether each point lies inside any polygon of `area` (even-odd ray casting).

    `points` is [..., 2]; the result has shape [...]. Padded vertices repeat the last real
    vertex, so together with the closing edge (last vertex → first) they form zero-length
    edges that never count as crossings.

    Only an edge that straddles a point's y can cross its ray, so horizontal and zero-length edges
    are dropped up front, and points are taken in bands of increasing y, each against the edges
    whose y-extent meets the band: the crossings counted are exactly those of every edge, at a
    fraction of the cost for areas of many small polygons (an Argoverse 1 raster's rectangles).
    """
    points = np.asarray(points, np.float64)
    if points.shape[-1] != 2:
        raise ValueError(f"points must have a trailing dimension of 2, got shape {points.shape}")
    flat = points.reshape(-1, 2)
    inside = np.zeros(flat.shape[0], bool)
    if len(area) == 0 or flat.shape[0] == 0:
        return inside.reshape(points.shape[:-1])
    start = area.vertices.astype(np.float64)  # [G, V, 2]
    end = np.roll(start, -1, axis=1)  # edge i runs from vertex i to vertex i + 1, the last one closes
    x1, y1 = start[..., 0].reshape(-1), start[..., 1].reshape(-1)  # [G*V], grouped by polygon
    x2, y2 = end[..., 0].reshape(-1), end[..., 1].reshape(-1)
    polygon = np.repeat(np.arange(start.shape[0]), start.shape[1])
    sloped = y1 != y2
    x1, y1, x2, y2, polygon = x1[sloped], y1[sloped], x2[sloped], y2[sloped], polygon[sloped]
    slope = (x2 - x1) / (y2 - y1)
    low, high = np.minimum(y1, y2), np.maximum(y1, y2)  # an edge straddles y when low <= y < high
    order = np.argsort(flat[:, 1], kind="stable")  # NaN last: such a point straddles no edge
    for lo in range(0, flat.shape[0], _BAND_POINTS):
        index = order[lo : lo + _BAND_POINTS]
        px, py = flat[index, 0:1], flat[index, 1:2]
        band = py[~np.isnan(py)]
        if band.size == 0:
            break
        edges = np.flatnonzero((low <= band[-1]) & (high > band[0]))
        if edges.size == 0:
            continue
        straddles = (y1[edges] > py) != (y2[edges] > py)  # [n, E]
        crossings = straddles & (px < x1[edges] + (py - y1[edges]) * slope[edges])
        owner = polygon[edges]
        first_edge = np.flatnonzero(np.concatenate([[True], owner[1:] != owner[:-1]]))
        parity = np.add.reduceat(crossings.astype(np.int32), first_edge, axis=1) % 2  # [n, polygons met]
        inside[index] = parity.any(axis=1)
    return inside.reshape(points.shape[:-1])


def project_to_polylines(points: np.ndarray, polylines: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest point of every polyline to every point.

    points [N, 2], polylines [L, P, 2] → (distance [N, L], projected point [N, L, 2],
    heading of the nearest segment [N, L]). Zero-length segments (padding) are handled: they
    project onto their single point, and take the heading of the polyline's previous segment
    where one exists.
    """
    points = np.asarray(points, np.float64)
    polylines = np.asarray(polylines, np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must be [N, 2], got shape {points.shape}")
    if polylines.ndim != 3 or polylines.shape[2] != 2 or polylines.shape[1] < 2:
        raise ValueError(f"polylines must be [L, P>=2, 2], got shape {polylines.shape}")
    start = polylines[:, :-1]  # [L, S, 2]
    delta = polylines[:, 1:] - start
    length_sq = (delta**2).sum(-1)  # [L, S]
    heading = _segment_headings(delta, length_sq)
    num_points, num_lines = points.shape[0], polylines.shape[0]
    distance = np.empty((num_points, num_lines))
    projected = np.empty((num_points, num_lines, 2))
    tangent = np.empty((num_points, num_lines))
    chunk = max(1, _POINT_CHUNK * 16 // max(1, num_lines * start.shape[1]))
    lines = np.arange(num_lines)[None, :]
    for lo in range(0, num_points, chunk):
        rel = points[lo : lo + chunk, None, None, :] - start[None]  # [n, L, S, 2]
        along = np.divide((rel * delta).sum(-1), length_sq, out=np.zeros(rel.shape[:-1]), where=length_sq > 0)
        along = np.clip(along, 0.0, 1.0)
        offset = rel - along[..., None] * delta
        dist_sq = (offset**2).sum(-1)  # [n, L, S]
        best = dist_sq.argmin(axis=2)  # [n, L]
        best_along = np.take_along_axis(along, best[..., None], axis=2)[..., 0]
        distance[lo : lo + chunk] = np.sqrt(np.take_along_axis(dist_sq, best[..., None], axis=2)[..., 0])
        projected[lo : lo + chunk] = start[lines, best] + best_along[..., None] * delta[lines, best]
        tangent[lo : lo + chunk] = heading[lines, best]
    return distance, projected, tangent


def _segment_headings(delta: np.ndarray, length_sq: np.ndarray) -> np.ndarray:
    """Heading of each segment; a zero-length segment inherits the last non-degenerate one before it."""
    heading = np.arctan2(delta[..., 1], delta[..., 0])
    real = length_sq > 0
    index = np.where(real, np.arange(real.shape[1])[None, :], 0)
    index = np.maximum.accumulate(index, axis=1)
    return np.take_along_axis(heading, index, axis=1)


def distance_to_boundaries(points: np.ndarray, lanes: Lanes) -> np.ndarray:
    """Minimum distance [N] from each point to any left or right lane boundary (inf without lanes)."""
    points = np.asarray(points, np.float64)
    if len(lanes) == 0:
        return np.full(points.shape[0], np.inf)
    boundaries = np.concatenate([lanes.left_boundary, lanes.right_boundary], axis=0)
    distance, _, _ = project_to_polylines(points, boundaries)
    return distance.min(axis=1)


def resample_polylines(polylines: list[np.ndarray], num_points: int) -> np.ndarray:
    """[L, num_points, 2] float32: each polyline resampled at equal arc-length spacing, ends kept.

    Polylines are padded with their last point (zero-length segments add no length), so the
    interpolation runs once over all of them.
    """
    longest = max(len(line) for line in polylines)
    padded = np.stack([np.concatenate([line, np.repeat(line[-1:], longest - len(line), 0)]) for line in polylines])
    if longest == 1:
        return np.repeat(padded, num_points, axis=1).astype(np.float32)
    segment_length = np.linalg.norm(np.diff(padded, axis=1), axis=-1)
    arc = np.concatenate([np.zeros((len(padded), 1)), np.cumsum(segment_length, axis=1)], axis=1)  # [L, N]
    target = arc[:, -1:] * np.linspace(0.0, 1.0, num_points)[None, :]  # [L, P]
    # the segment each target falls in: last arc point at or below it, never the final point
    segment = np.clip((arc[:, None, :] <= target[:, :, None]).sum(-1) - 1, 0, longest - 2)
    start = np.take_along_axis(arc, segment, axis=1)
    length = np.take_along_axis(segment_length, segment, axis=1)
    fraction = np.where(length > 0, (target - start) / np.where(length > 0, length, 1.0), 0.0)
    rows = np.arange(len(padded))[:, None]
    a, b = padded[rows, segment], padded[rows, segment + 1]
    return (a + fraction[..., None] * (b - a)).astype(np.float32)
