"""Trajectory metrics over K modes, on plain arrays so that each one can be checked by hand.

Accuracy follows the argoverse-api / av2 convention: the best mode of an agent is the one with
the smallest final displacement error, and minADE is that mode's ADE (not the smallest ADE).
"""

from __future__ import annotations

import numpy as np

from hybrid.core.geometry import wrap_angle
from hybrid.data.geometry import points_in_drivable_area
from hybrid.data.scene import DrivableArea


def displacement_errors(
    trajectories: np.ndarray, ground_truth: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """ADE and FDE of every mode: `[N, K, F, 2]`, `[N, F, 2]`, `[N, F]` -> `ade [N, K]`, `fde [N, K]`.

    ADE averages over the valid future steps only; FDE is taken at the last valid step, so a
    track that ends early is scored where the ground truth still exists.
    """
    if trajectories.ndim != 4 or ground_truth.shape != (trajectories.shape[0], *trajectories.shape[2:]):
        raise ValueError(
            f"trajectories {trajectories.shape} and ground_truth {ground_truth.shape} must be [N, K, F, 2] "
            "and [N, F, 2]"
        )
    if valid.shape != ground_truth.shape[:2]:
        raise ValueError(f"valid {valid.shape} must be [N, F] = {ground_truth.shape[:2]}")
    if not valid.any(axis=1).all():
        raise ValueError("every agent needs at least one valid future step to be scored")
    errors = np.linalg.norm(trajectories - ground_truth[:, None], axis=-1)  # [N, K, F]
    weights = valid[:, None, :]
    ade = np.where(weights, errors, 0.0).sum(axis=-1) / weights.sum(axis=-1)
    last_valid = valid.shape[1] - 1 - np.argmax(valid[:, ::-1], axis=1)  # [N]
    fde = np.take_along_axis(errors, last_valid[:, None, None], axis=2)[..., 0]
    return ade, fde


def accuracy_metrics(
    ade: np.ndarray, fde: np.ndarray, probabilities: np.ndarray, miss_threshold: float
) -> dict[str, float]:
    """minADE, minFDE, MR and brier-minFDE, averaged over agents, from per-mode errors `[N, K]`.

    brier-minFDE = minFDE + (1 - p_best)^2 with p_best the probability of the min-FDE mode, as in
    av2's `compute_brier_fde` evaluated at the best mode.
    """
    if ade.shape != fde.shape or probabilities.shape != fde.shape or fde.ndim != 2:
        raise ValueError(f"ade {ade.shape}, fde {fde.shape} and probabilities {probabilities.shape} must be [N, K]")
    if fde.shape[0] == 0:
        raise ValueError("no agents to score: accuracy metrics are undefined")
    rows = np.arange(fde.shape[0])
    best = fde.argmin(axis=1)
    min_fde = fde[rows, best]
    p_best = probabilities[rows, best]
    return {
        "minADE": float(ade[rows, best].mean()),
        "minFDE": float(min_fde.mean()),
        "MR": float((min_fde > miss_threshold).mean()),
        "brier_minFDE": float((min_fde + (1.0 - p_best) ** 2).mean()),
    }


def mode_compliance(trajectories: np.ndarray, area: DrivableArea) -> np.ndarray:
    """Per agent, the fraction of its K trajectories `[N, K, F, 2]` whose every point is drivable."""
    inside = points_in_drivable_area(trajectories, area)  # [N, K, F]
    return inside.all(axis=2).mean(axis=1)


def drivable_area_compliance(trajectories: np.ndarray, area: DrivableArea | None) -> float | None:
    """DAC of one scene's agents; None without a map, so that a caller records it as absent."""
    if area is None or trajectories.shape[0] == 0:
        return None
    return float(mode_compliance(trajectories, area).mean())


def colliding_pairs(positions: np.ndarray, collision_distance: float) -> tuple[int, int]:
    """Pairs of agents `[M, F, 2]` that come closer than `collision_distance` at the same step.

    Returns `(colliding, total)` pair counts, so that scenes can be pooled by the caller.
    """
    num_agents = positions.shape[0]
    if num_agents < 2:
        return 0, 0
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1).min(axis=-1)  # [M, M]
    first, second = np.triu_indices(num_agents, k=1)
    return int((gaps[first, second] < collision_distance).sum()), int(first.size)


def collision_rate(scene_positions: list[np.ndarray], collision_distance: float) -> float | None:
    """Pooled pair collision rate over scenes (or joint samples), each `[M, F, 2]`.

    Pairs are counted over all of them together, so a scene with many agents weighs more than one
    with two; scenes with fewer than two agents contribute no pairs. None when there are no pairs.
    """
    counts = np.array([colliding_pairs(p, collision_distance) for p in scene_positions], np.int64)
    total = int(counts[:, 1].sum()) if counts.size else 0
    if total == 0:
        return None
    return float(counts[:, 0].sum() / total)


def joint_collision_counts(joint: np.ndarray, collision_distance: float) -> tuple[int, int]:
    """Colliding and total agent pairs `(colliding, total)` over the joint samples of one scene.

    `joint` is `[M, K, F, 2]`: column r is joint sample r (`hybrid.core.prediction.joint_samples`); the pairs of each
    sample are counted, and the samples are pooled.
    """
    counts = [colliding_pairs(joint[:, r], collision_distance) for r in range(joint.shape[1])]
    return sum(c for c, _ in counts), sum(t for _, t in counts)


def joint_overlap_counts(joint: np.ndarray, focal: np.ndarray, collision_distance: float) -> tuple[int, int]:
    """Joint samples in which a focal agent comes within `collision_distance` of another agent at the same step.

    `joint` `[M, K, F, 2]` (column r is joint sample r), `focal` `[M]` bool. Returns `(overlapping, total)`
    over (focal agent, joint sample) pairs; an agent alone in its scene never overlaps.
    """
    focal_rows = np.flatnonzero(focal)
    if focal_rows.size == 0:
        return 0, 0
    num_agents, num_samples = joint.shape[:2]
    if num_agents < 2:
        return 0, int(focal_rows.size * num_samples)
    gaps = np.linalg.norm(joint[focal_rows, None] - joint[None], axis=-1).min(axis=-1)  # [n_focal, M, K]
    gaps[np.arange(focal_rows.size), focal_rows] = np.inf  # not with itself
    overlapping = gaps.min(axis=1) < collision_distance  # [n_focal, K]
    return int(overlapping.sum()), int(overlapping.size)


def pooled_rate(counts: list[tuple[int, int]]) -> float | None:
    """Sum of numerators over sum of denominators; None when the denominators sum to zero."""
    total = sum(t for _, t in counts)
    return None if total == 0 else float(sum(c for c, _ in counts) / total)


def top1_trajectories(trajectories: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
    """The highest-probability mode of each agent: `[N, K, F, 2]`, `[N, K]` -> `[N, F, 2]` (joint sample 1)."""
    best = probabilities.argmax(axis=1)
    return trajectories[np.arange(trajectories.shape[0]), best]


def kinematic_feasibility(
    trajectories: np.ndarray,
    current_position: np.ndarray,
    current_velocity: np.ndarray,
    dt: float,
    max_curvature: float,
    max_acceleration: float,
    min_curvature_speed: float,
    stride: int = 1,
    velocity_time: np.ndarray | None = None,
) -> np.ndarray:
    """Which trajectories `[N, K, F, 2]` a vehicle could drive: a bool `[N, K]`.

    Velocities are differences over `stride` steps (`stride` = 1: backward differences at `dt`) of the
    path that starts at the current position `[N, 2]`; each refers to the middle of its window. The first
    one is compared with the start velocity `[N, 2]`, which refers to `velocity_time` `[N]` (s, <= 0,
    default 0: the current step), so a jump at the handover from the observation counts too. Accelerations
    are velocity differences `stride` steps apart over the time between them; a trajectory is feasible when
    the magnitude of every acceleration (longitudinal and lateral together) stays at or below
    `max_acceleration` and every curvature (heading change per metre travelled between the same pairs)
    at or below `max_curvature`. Curvature is ignored where either speed is below `min_curvature_speed`,
    where the heading of a near-standstill is noise. Differencing over `stride` steps divides the noise
    of positions by about `stride` in velocity and `stride`² in acceleration: with the 0.05 m observation
    noise of the synthetic data, backward differences at 0.1 s put about 12 m/s² of noise on every
    acceleration of the ground truth itself.
    """
    n, k, num_future = trajectories.shape[:3]
    stride = max(1, min(stride, num_future))
    start = np.broadcast_to(current_position[:, None, None, :], (n, k, 1, 2))
    path = np.concatenate([start, trajectories], axis=2)  # [N, K, F + 1, 2]
    window = (path[:, :, stride:] - path[:, :, :-stride]) / (stride * dt)  # [N, K, F + 1 - stride, 2]
    window_time = (np.arange(stride, num_future + 1) - stride / 2) * dt
    start_time = np.zeros(n) if velocity_time is None else np.asarray(velocity_time, np.float64)
    initial = np.broadcast_to(current_velocity[:, None, None, :], (n, k, 1, 2))
    # pairs (earlier, later): the start velocity and the first window, then windows `stride` apart
    earlier = np.concatenate([initial, window[:, :, :-stride]], axis=2)
    later = np.concatenate([window[:, :, :1], window[:, :, stride:]], axis=2)
    gap = np.concatenate(
        [(window_time[0] - start_time)[:, None], np.full((n, later.shape[2] - 1), stride * dt)], axis=1
    )[:, None]  # [N, 1, pairs]
    acceleration = np.linalg.norm(later - earlier, axis=-1) / gap

    speed_earlier, speed_later = np.linalg.norm(earlier, axis=-1), np.linalg.norm(later, axis=-1)
    turn = np.arctan2(earlier[..., 1], earlier[..., 0]) - np.arctan2(later[..., 1], later[..., 0])
    turn = np.abs(wrap_angle(turn))  # in [0, pi]
    travelled = 0.5 * (speed_earlier + speed_later) * gap
    moving = (speed_earlier >= min_curvature_speed) & (speed_later >= min_curvature_speed)
    curvature = np.where(moving, turn / np.maximum(travelled, 1e-9), 0.0)
    return (acceleration <= max_acceleration).all(axis=2) & (curvature <= max_curvature).all(axis=2)


def goal_reach_rate(trajectories: np.ndarray, key_positions: np.ndarray, key_steps: np.ndarray, radius: float) -> float:
    """Share of (agent, mode, key step) triples where the trajectory is within `radius` of its key position.

    trajectories [N, K, F, 2], key_positions [N, K, n_key, 2], key_steps 1-based future steps [n_key].
    """
    reached = trajectories[:, :, np.asarray(key_steps) - 1] - key_positions
    return float(np.mean(np.linalg.norm(reached, axis=-1) <= radius))
