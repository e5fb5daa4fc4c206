"""The one evaluation every predictor goes through, so that the rows of a table are comparable.

`evaluate` returns the means a run logs; `evaluate_scenes` returns the same means and the per-scene table
they come from, so that two rows can be compared scene by scene (`hybrid.report`'s paired bootstrap).
The table has one row per scored focal agent (a scene without one keeps a single row with an empty
`agent_id` and NaN accuracy). Its columns follow one convention that `table_means` and the report read
without knowing the metric names:

- an agent-level column (`minADE`, `minFDE`, `miss`, `brier_minFDE`) is averaged over the table's rows;
- a scene-level column `X` comes with `n_X`, the count it is a rate over (agents, pairs, trajectories), repeated
  on every row of its scene; its mean is the `n_X`-weighted mean over scenes, i.e. the pooled rate. A metric
  added to `scene_level_metrics` flows into the table, the means and the report by this rule alone.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hybrid.core.console import progress
from hybrid.core.prediction import Prediction, joint_samples, rows_by_scene
from hybrid.data.scene import Scene
from hybrid.data.state import agent_states
from hybrid.eval import metrics
from hybrid.eval.config import EvalConfig

AGENT_COLUMNS = ("minADE", "minFDE", "miss", "brier_minFDE")
ID_COLUMNS = ("scene_id", "agent_id")
MEAN_NAMES = {"miss": "MR"}  # per-scene column → the name of its mean
WEIGHT_PREFIX = "n_"


def evaluate(
    prediction: Prediction, scenes: list[Scene], cfg: EvalConfig, label: str = "evaluation"
) -> dict[str, float]:
    """Score a prediction for `scenes`; the caller adds the split prefix (`val_`, `test_`).

    - minADE, minFDE, MR, brier_minFDE: over the focal agents whose final future step is valid.
    - DAC: the leaderboard's drivable-area compliance by default (`cfg.dac_agents=focal`: the focal agents, every
      mode), over the scenes that have a drivable area; DAC_all the same over every predicted agent. The keys
      are absent when no scene has a drivable area (absent, never a made-up 1.0).
    - collision_rate: on the joint samples (`hybrid.core.prediction.joint_samples`: joint sample r is every
      agent's rank-r mode, the one the RL rollout simulates together), the pooled pairs of predicted
      agents that come closer than `cfg.collision_distance` at the same step, over every scene and
      joint sample; absent when no scene has two predicted agents.
    - overlap_rate: share of (focal agent, joint sample) pairs in which the focal agent's trajectory
      comes within `cfg.collision_distance` of another predicted agent's trajectory in the same
      joint sample at the same step (`metrics.joint_overlap_counts`).
    - feasible_rate: share of all predicted trajectories (every agent, every mode) that pass
      `metrics.kinematic_feasibility` with positions differenced over `cfg.feasibility_stride` steps,
      starting from the shared current-state estimate (`hybrid.data.state.start_states`, the one the
      baselines and the RL env start from): the handover from the observation is judged against the
      state the predictors were given, and neither it nor the path is failed for observation noise.

    A progress bar named `label` counts the scenes (hybrid/core/console.py: only on a terminal, only if slow).

    Raises ValueError when a focal agent observed at the current step has no prediction, when the
    prediction does not fit the scenes, or when there is no focal agent to score.
    """
    return evaluate_scenes(prediction, scenes, cfg, label)[0]


def evaluate_scenes(
    prediction: Prediction, scenes: list[Scene], cfg: EvalConfig, label: str = "evaluation"
) -> tuple[dict[str, float], pd.DataFrame]:
    """`evaluate`'s means and the per-scene table they are the means of (see the module docstring), with a
    progress bar named `label` over the scenes."""
    _check_prediction(prediction, scenes)
    rows_of_scene = rows_by_scene(prediction.scene_index, len(scenes))
    scored_rows, ground_truth, ground_truth_valid, scored_scene = [], [], [], []
    per_scene = progress(zip(scenes, rows_of_scene, strict=True), desc=label, total=len(scenes), unit="scene")
    for s, (scene, rows) in enumerate(per_scene):
        agents = prediction.agent_index[rows]
        _check_agents(scene, agents)
        future = slice(scene.num_observed, None)
        scored = scene.agents.focal[agents] & scene.agents.valid[agents, -1]
        scored_rows.append(rows[scored])
        scored_scene.append(np.full(int(scored.sum()), s))
        ground_truth.append(scene.agents.position[agents[scored], future])
        ground_truth_valid.append(scene.agents.valid[agents[scored], future])

    scored_rows = np.concatenate(scored_rows)
    if scored_rows.size == 0:
        raise ValueError(f"none of the {len(scenes)} scenes has a focal agent with a valid final future step to score")
    ade, fde = metrics.displacement_errors(
        prediction.trajectories[scored_rows], np.concatenate(ground_truth), np.concatenate(ground_truth_valid)
    )
    results = metrics.accuracy_metrics(ade, fde, prediction.probabilities[scored_rows], cfg.miss_threshold)
    agent_table = _agent_table(prediction, scenes, scored_rows, np.concatenate(scored_scene), ade, fde, cfg)
    scene_level = scene_level_metrics(prediction, scenes, rows_of_scene, cfg)
    for name, (values, counts) in scene_level.items():
        total = counts.sum()
        if total > 0:  # pooled over the scenes that have any
            results[name] = float(np.nansum(values * counts) / total)
    return results, _per_scene_table(scenes, agent_table, scene_level)


def scene_level_metrics(
    prediction: Prediction, scenes: list[Scene], rows_of_scene: list[np.ndarray], cfg: EvalConfig
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each scene-level metric as (rate per scene, count it is a rate over), NaN and 0 where a scene has none."""
    num = len(scenes)
    out = {name: (np.full(num, np.nan), np.zeros(num)) for name in ("DAC", "DAC_all", "collision_rate", "overlap_rate")}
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
    out["feasible_rate"] = (np.full(num, np.nan), np.zeros(num))
    for s, (scene, rows) in enumerate(zip(scenes, rows_of_scene, strict=True)):
        agents = prediction.agent_index[rows]
        trajectories = prediction.trajectories[rows]
        if scene.drivable_area is not None and rows.size:
            compliance = metrics.mode_compliance(trajectories, scene.drivable_area)  # [agents]
            focal = scene.agents.focal[agents]
            judged = {"DAC": focal if cfg.dac_agents == "focal" else np.ones(rows.size, bool), "DAC_all": None}
            for name, mask in judged.items():
                chosen = compliance if mask is None else compliance[mask]
                if chosen.size:
                    out[name][0][s], out[name][1][s] = chosen.mean(), chosen.size
        compatibility = scene_compatibility(
            trajectories, prediction.probabilities[rows], scene.agents.focal[agents], cfg.collision_distance
        )
        for name, (hits, count) in zip(("collision_rate", "overlap_rate"), compatibility, strict=True):
            if count:
                out[name][0][s], out[name][1][s] = hits / count, count
        if rows.size:
            out["feasible_rate"][0][s], out["feasible_rate"][1][s] = feasible[rows].mean(), feasible[rows].size
    return out


def _agent_table(
    prediction: Prediction,
    scenes: list[Scene],
    scored_rows: np.ndarray,
    scored_scene: np.ndarray,
    ade: np.ndarray,
    fde: np.ndarray,
    cfg: EvalConfig,
) -> pd.DataFrame:
    best = fde.argmin(axis=1)
    index = np.arange(fde.shape[0])
    min_fde = fde[index, best].astype(np.float64)
    p_best = prediction.probabilities[scored_rows][index, best].astype(np.float64)
    agent_ids = [
        str(scenes[s].agents.id[a]) for s, a in zip(scored_scene, prediction.agent_index[scored_rows], strict=True)
    ]
    return pd.DataFrame(
        {
            "scene": scored_scene,
            "agent_id": agent_ids,
            "minADE": ade[index, best].astype(np.float64),
            "minFDE": min_fde,
            "miss": (min_fde > cfg.miss_threshold).astype(np.float64),
            "brier_minFDE": min_fde + (1.0 - p_best) ** 2,
        }
    )


def _per_scene_table(
    scenes: list[Scene], agent_table: pd.DataFrame, scene_level: dict[str, tuple[np.ndarray, np.ndarray]]
) -> pd.DataFrame:
    unscored = sorted(set(range(len(scenes))) - set(agent_table["scene"].tolist()))
    if unscored:
        filler = pd.DataFrame({"scene": unscored, "agent_id": [""] * len(unscored)})
        agent_table = pd.concat([agent_table, filler], ignore_index=True).sort_values("scene", kind="stable")
    scene = agent_table.pop("scene").to_numpy()
    table = pd.DataFrame({"scene_id": [scenes[s].scene_id for s in scene]})
    table = pd.concat([table, agent_table.reset_index(drop=True)], axis=1)
    for name, (values, counts) in scene_level.items():
        table[name] = values[scene]
        table[WEIGHT_PREFIX + name] = counts[scene]
    return table.reset_index(drop=True)


def scene_columns(table: pd.DataFrame) -> list[str]:
    """The scene-level metric columns of a per-scene table: those with an `n_` companion."""
    return [c for c in table.columns if WEIGHT_PREFIX + c in table.columns]


def agent_columns(table: pd.DataFrame) -> list[str]:
    """The agent-level metric columns of a per-scene table: every other numeric column."""
    skip = set(ID_COLUMNS) | set(scene_columns(table)) | {c for c in table.columns if c.startswith(WEIGHT_PREFIX)}
    return [c for c in table.columns if c not in skip and pd.api.types.is_numeric_dtype(table[c])]


def table_means(table: pd.DataFrame) -> dict[str, float]:
    """The means `evaluate` logs, recomputed from a per-scene table by the module's convention."""
    out = {}
    for column in agent_columns(table):
        values = table[column].dropna()
        if len(values):
            out[MEAN_NAMES.get(column, column)] = float(values.mean())
    scenes = table.drop_duplicates("scene_id")
    for column in scene_columns(table):
        weights = scenes[WEIGHT_PREFIX + column].to_numpy(float)
        if weights.sum() > 0:
            out[column] = float(np.nansum(scenes[column].to_numpy(float) * weights) / weights.sum())
    return out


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
