"""Key-position calibration: move implausible key positions onto a lane of the right direction.

A key position is implausible when it lies outside the drivable area or farther than
`lane_distance` from every lane centerline. It is projected onto the nearest centerline whose
direction of travel at the projection agrees with the agent's heading there within
`heading_tolerance` degrees; without such a lane it stays. Scenes without a map are untouched.
"""

from __future__ import annotations

import numpy as np

from hybrid.core.prediction import rows_by_scene
from hybrid.data.geometry import points_in_drivable_area, project_to_polylines
from hybrid.data.scene import Scene


def calibrate_key_positions(
    positions: np.ndarray,
    headings: np.ndarray,
    scene_index: np.ndarray,
    scenes: list[Scene],
    lane_distance: float,
    heading_tolerance: float,
) -> tuple[np.ndarray, dict[str, float]]:
    """`positions [N, K, n_key, 2]` and `headings [N, K, n_key]` (world frame) → calibrated positions, stats.

    Stats: `rectified_fraction` over all key positions; `key_dac_raw` and `key_dac_calibrated`, the
    share of key positions inside the drivable area before and after, over the scenes with a map
    (absent when no scene has one).
    """
    if positions.shape[:-1] != headings.shape or positions.shape[-1] != 2:
        raise ValueError(
            f"positions {positions.shape} must be [N, K, n_key, 2] and headings {headings.shape} [N, K, n_key]"
        )
    if scene_index.shape != positions.shape[:1]:
        raise ValueError(f"scene_index {scene_index.shape} must have one entry per row of positions {positions.shape}")
    calibrated = positions.copy()
    min_agreement = np.cos(np.deg2rad(heading_tolerance))
    moved = inside_raw = inside_calibrated = mapped = 0
    for scene, rows in zip(scenes, rows_by_scene(scene_index, len(scenes)), strict=True):
        if rows.size == 0 or not scene.has_map:
            continue
        points = positions[rows].reshape(-1, 2).astype(np.float64)
        heading = headings[rows].reshape(-1).astype(np.float64)
        on_road = points_in_drivable_area(points, scene.drivable_area)
        distance, projected, lane_heading = project_to_polylines(points, scene.lanes.centerline)
        implausible = ~on_road | (distance.min(axis=1) > lane_distance)
        agrees = np.cos(lane_heading - heading[:, None]) >= min_agreement  # [M, L]
        candidate = np.where(agrees, distance, np.inf)
        nearest = candidate.argmin(axis=1)
        move = implausible & np.isfinite(candidate.min(axis=1))
        result = points.copy()
        result[move] = projected[np.flatnonzero(move), nearest[move]]
        calibrated[rows] = result.reshape(positions[rows].shape).astype(positions.dtype)
        moved += int(move.sum())
        inside_raw += int(on_road.sum())
        inside_calibrated += int(points_in_drivable_area(result, scene.drivable_area).sum())
        mapped += points.shape[0]
    total = int(np.prod(positions.shape[:-1]))
    stats = {"rectified_fraction": moved / total if total else 0.0}
    if mapped:
        stats["key_dac_raw"] = inside_raw / mapped
        stats["key_dac_calibrated"] = inside_calibrated / mapped
    return calibrated, stats
