"""The one evaluation every predictor goes through, so that the rows of a table are comparable."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import Scene
from hybrid.eval import metrics
from hybrid.eval.baselines import agent_states, rows_by_scene
from hybrid.eval.config import EvalConfig
from hybrid.eval.prediction import Prediction, joint_samples


def evaluate(prediction: Prediction, scenes: list[Scene], cfg: EvalConfig) -> dict[str, float]:
    """Score a prediction for `scenes`; the caller adds the split prefix (`val_`, `test_`).

    - minADE, minFDE, MR, brier_minFDE: over the focal agents whose final future step is valid.
    - DAC: over the predicted agents (all of them, or the focal ones only as in argoverse-api, per
      `cfg.dac_agents`) of the scenes that have a drivable area; the key is absent when no scene
      has one (absent, never a made-up 1.0).
    - collision_rate: on the joint samples (`prediction.joint_samples`: joint sample r is every
      agent's rank-r mode, the one the RL rollout simulates together), the pooled pairs of predicted
      agents that come closer than `cfg.collision_distance` at the same step, over every scene and
      joint sample; absent when no scene has two predicted agents.
    - overlap_rate: share of (focal agent, joint sample) pairs in which the focal agent's trajectory
      comes within `cfg.collision_distance` of another predicted agent's trajectory in the same
      joint sample at the same step (`metrics.joint_overlap_counts`).
    - feasible_rate: share of all predicted trajectories (every agent, every mode) that pass
      `metrics.kinematic_feasibility`, starting from the velocity fitted over the last
      `cfg.velocity_window` observed positions (`baselines.agent_states`): a source whose velocity
      is a last-step difference of noisy positions (AV1) would otherwise fail smooth predictions
      at their first step for noise alone.

    Raises ValueError when a focal agent observed at the current step has no prediction, when the
    prediction does not fit the scenes, or when there is no focal agent to score.
    """
    _check_prediction(prediction, scenes)
    rows_of_scene = rows_by_scene(prediction.scene_index, len(scenes))
    scored_rows, ground_truth, ground_truth_valid = [], [], []
    compliance, collisions, overlaps = [], [], []
    for scene, rows in zip(scenes, rows_of_scene, strict=True):
        agents = prediction.agent_index[rows]
        _check_agents(scene, agents)
        future = slice(scene.num_observed, None)

        scored = scene.agents.focal[agents] & scene.agents.valid[agents, -1]
        scored_rows.append(rows[scored])
        ground_truth.append(scene.agents.position[agents[scored], future])
        ground_truth_valid.append(scene.agents.valid[agents[scored], future])

        trajectories = prediction.trajectories[rows]
        judged = scene.agents.focal[agents] if cfg.dac_agents == "focal" else np.ones(rows.size, bool)
        if scene.drivable_area is not None and judged.any():
            compliance.append(metrics.mode_compliance(trajectories[judged], scene.drivable_area))
        collision, overlap = scene_compatibility(
            trajectories, prediction.probabilities[rows], scene.agents.focal[agents], cfg.collision_distance
        )
        collisions.append(collision)
        overlaps.append(overlap)

    scored_rows = np.concatenate(scored_rows)
    if scored_rows.size == 0:
        raise ValueError(f"none of the {len(scenes)} scenes has a focal agent with a valid final future step to score")
    ade, fde = metrics.displacement_errors(
        prediction.trajectories[scored_rows], np.concatenate(ground_truth), np.concatenate(ground_truth_valid)
    )
    results = metrics.accuracy_metrics(ade, fde, prediction.probabilities[scored_rows], cfg.miss_threshold)
    if compliance:
        results["DAC"] = float(np.concatenate(compliance).mean())
    collision_rate = metrics.pooled_rate(collisions)
    if collision_rate is not None:
        results["collision_rate"] = collision_rate
    overlap_rate = metrics.pooled_rate(overlaps)
    if overlap_rate is not None:
        results["overlap_rate"] = overlap_rate
    states = agent_states(scenes, prediction.scene_index, prediction.agent_index, cfg.velocity_window)
    feasible = metrics.kinematic_feasibility(
        prediction.trajectories,
        states.position,
        states.velocity,
        dt=scenes[0].dt,
        max_curvature=cfg.max_curvature,
        max_acceleration=cfg.max_acceleration,
        min_curvature_speed=cfg.min_curvature_speed,
    )
    results["feasible_rate"] = float(feasible.mean())
    return results


def scene_compatibility(
    trajectories: np.ndarray, probabilities: np.ndarray, focal: np.ndarray, collision_distance: float
) -> tuple[tuple[int, int], tuple[int, int]]:
    """One scene's `(colliding, pairs)` and `(overlapping, focal samples)` counts on its joint samples.

    `trajectories` [M, K, F, 2] and `probabilities` [M, K] of the scene's predicted agents, `focal` [M]:
    the per-scene numerators and denominators that `evaluate` pools into collision_rate and overlap_rate.
    """
    joint = joint_samples(trajectories, probabilities)
    return (
        metrics.joint_collision_counts(joint, collision_distance),
        metrics.joint_overlap_counts(joint, focal, collision_distance),
    )


def _check_prediction(prediction: Prediction, scenes: list[Scene]) -> None:
    if not scenes:
        raise ValueError("evaluate needs at least one scene")
    num_future = prediction.trajectories.shape[2]
    for scene in scenes:
        if scene.num_future != num_future:
            raise ValueError(
                f"scene {scene.scene_id}: num_future {scene.num_future} != prediction horizon {num_future}"
            )
        if scene.dt != scenes[0].dt:
            raise ValueError(f"scene {scene.scene_id}: dt {scene.dt} != {scenes[0].dt} of the first scene")
    if not np.isfinite(prediction.trajectories).all():
        raise ValueError("prediction.trajectories contains non-finite values")
    probabilities = prediction.probabilities
    if (probabilities < 0).any() or (probabilities > 1).any() or not np.allclose(probabilities.sum(1), 1, atol=1e-3):
        raise ValueError("prediction.probabilities must lie in [0, 1] and sum to 1 over the modes")


def _check_agents(scene: Scene, agents: np.ndarray) -> None:
    """Predicted agents must exist, be observed now, be unique, and cover every observed focal agent."""
    num_agents = len(scene.agents)
    if agents.size and (agents.min() < 0 or agents.max() >= num_agents):
        raise ValueError(f"scene {scene.scene_id}: prediction.agent_index outside [0, {num_agents})")
    if np.unique(agents).size != agents.size:
        raise ValueError(f"scene {scene.scene_id}: an agent is predicted more than once")
    observed_now = scene.agents.valid[:, scene.current_step]
    unobserved = agents[~observed_now[agents]]
    if unobserved.size:
        raise ValueError(
            f"scene {scene.scene_id}: agents {scene.agents.id[unobserved].tolist()} are predicted "
            "but not observed at the current step"
        )
    predicted = np.zeros(num_agents, bool)
    predicted[agents] = True
    missing = np.flatnonzero(scene.agents.focal & observed_now & ~predicted)
    if missing.size:
        raise ValueError(f"scene {scene.scene_id}: focal agents {scene.agents.id[missing].tolist()} have no prediction")
