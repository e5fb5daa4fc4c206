"""The one evaluation every predictor goes through, so that the rows of a table are comparable."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import Scene
from hybrid.eval import metrics
from hybrid.eval.baselines import agent_states, rows_by_scene
from hybrid.eval.config import EvalConfig
from hybrid.eval.prediction import Prediction


def evaluate(prediction: Prediction, scenes: list[Scene], cfg: EvalConfig) -> dict[str, float]:
    """Score a prediction for `scenes`; the caller adds the split prefix (`val_`, `test_`).

    - minADE, minFDE, MR, brier_minFDE: over the focal agents whose final future step is valid.
    - DAC: over the predicted agents (all of them, or the focal ones only as in argoverse-api, per
      `cfg.dac_agents`) of the scenes that have a drivable area; the key is absent when no scene
      has one (absent, never a made-up 1.0).
    - collision_rate: pooled pairs of predicted agents whose top-1 modes come closer than
      `cfg.collision_distance` at the same step (see `metrics.collision_rate`); absent when no
      scene has two predicted agents.
    - feasible_rate: share of all predicted trajectories (every agent, every mode) that pass
      `metrics.kinematic_feasibility` with positions differenced over `cfg.feasibility_stride` steps,
      starting from the shared current-state estimate (`hybrid.data.state.start_states`, the one the
      baselines and the RL env start from): the handover from the observation is judged against the
      state the predictors were given, and neither it nor the path is failed for observation noise.

    Raises ValueError when a focal agent observed at the current step has no prediction, when the
    prediction does not fit the scenes, or when there is no focal agent to score.
    """
    _check_prediction(prediction, scenes)
    rows_of_scene = rows_by_scene(prediction.scene_index, len(scenes))
    scored_rows, ground_truth, ground_truth_valid = [], [], []
    compliance, top1_per_scene = [], []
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
        top1_per_scene.append(metrics.top1_trajectories(trajectories, prediction.probabilities[rows]))

    scored_rows = np.concatenate(scored_rows)
    if scored_rows.size == 0:
        raise ValueError(f"none of the {len(scenes)} scenes has a focal agent with a valid final future step to score")
    ade, fde = metrics.displacement_errors(
        prediction.trajectories[scored_rows], np.concatenate(ground_truth), np.concatenate(ground_truth_valid)
    )
    results = metrics.accuracy_metrics(ade, fde, prediction.probabilities[scored_rows], cfg.miss_threshold)
    if compliance:
        results["DAC"] = float(np.concatenate(compliance).mean())
    collision_rate = metrics.collision_rate(top1_per_scene, cfg.collision_distance)
    if collision_rate is not None:
        results["collision_rate"] = collision_rate
    states = agent_states(scenes, prediction.scene_index, prediction.agent_index)
    feasible = metrics.kinematic_feasibility(
        prediction.trajectories,
        states.position,
        states.velocity,
        dt=scenes[0].dt,
        max_curvature=cfg.max_curvature,
        max_acceleration=cfg.max_acceleration,
        min_curvature_speed=cfg.min_curvature_speed,
        stride=cfg.feasibility_stride,
        velocity_time=states.velocity_time,
    )
    results["feasible_rate"] = float(feasible.mean())
    return results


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
