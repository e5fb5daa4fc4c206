"""The feasibility metric judges the prediction, not the observation noise or the handover estimate."""

import numpy as np
import pytest

from hybrid.core.prediction import Prediction
from hybrid.data.config import SyntheticConfig
from hybrid.data.scene import prediction_targets
from hybrid.data.state import agent_states
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.eval import metrics
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate


def _ground_truth_as_prediction(scenes):
    rows = []
    for index, scene in enumerate(scenes):
        agents = prediction_targets(scene)
        rows += [(index, agent) for agent in agents if scene.agents.valid[agent, scene.num_observed :].all()]
    scene_index, agent_index = np.array(rows).T
    trajectories = np.stack([scenes[s].agents.position[a, scenes[s].num_observed :] for s, a in rows])[:, None]
    return Prediction(trajectories, np.ones((len(rows), 1), np.float32), scene_index, agent_index), scenes


@pytest.fixture(scope="module")
def noisy_scenes():
    return generate_scenes(SyntheticConfig(), 20, 30, 0.1, 11, 30)  # the default data: 0.05 m position noise


def test_the_ground_truth_scored_as_a_prediction_is_feasible_on_the_default_synthetic_data(noisy_scenes):
    prediction, scenes = _ground_truth_as_prediction(noisy_scenes)
    assert evaluate(prediction, scenes, EvalConfig())["feasible_rate"] >= 0.95
    # one-step differences turn the 0.05 m noise into ~12 m/s^2 of acceleration: the same truth fails everywhere
    assert evaluate(prediction, scenes, EvalConfig(feasibility_stride=1))["feasible_rate"] < 0.05


def test_a_prediction_that_stops_dead_at_the_handover_is_still_caught(noisy_scenes):
    prediction, scenes = _ground_truth_as_prediction(noisy_scenes)
    states = agent_states(scenes, prediction.scene_index, prediction.agent_index)
    fast = states.speed > 6.0  # from > 6 m/s to a standstill within the first 0.45 s: > 13 m/s^2
    assert fast.sum() >= 50
    cfg = EvalConfig()

    def feasible(trajectories: np.ndarray) -> np.ndarray:
        return metrics.kinematic_feasibility(
            trajectories[fast],
            states.position[fast],
            states.velocity[fast],
            scenes[0].dt,
            cfg.max_curvature,
            cfg.max_acceleration,
            cfg.min_curvature_speed,
            cfg.feasibility_stride,
            states.velocity_time[fast],
        )

    standing = np.repeat(states.position[:, None, None], prediction.trajectories.shape[2], axis=2)
    assert feasible(prediction.trajectories).mean() >= 0.9
    assert not feasible(standing).any()
