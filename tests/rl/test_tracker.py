import numpy as np
import pytest

from hybrid.data.config import SyntheticConfig
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate
from hybrid.rl.config import EnvConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.pool import build_pool
from hybrid.rl.rollout import TrackerPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.rl.tracker import KeyTracker

RL, ENV, TRACKER = RLConfig(), EnvConfig(), TrackerConfig()


@pytest.fixture(scope="module")
def scenes():
    return generate_scenes(SyntheticConfig(), 20, 30, 0.1, 5, 16)


def test_tracker_stays_inside_the_env_bounds_and_the_friction_circle_at_every_step(scenes):
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    pool = build_pool(scenes, keys, ENV, RL)
    env = SubSceneVecEnv(pool, ENV, RewardConfig(), RL.key_steps, 0.1, int(pool.num_agents.sum()), 0, shuffle=False)
    env.reset()
    tracker = KeyTracker(ENV, TRACKER, 0.1)
    saturated, worst = 0, 0.0
    for _ in range(max(RL.key_steps) - 1):  # the last step auto-resets the env's state
        before = env.state
        action = tracker.act(env.state, env.key_path, env.t)
        assert action.shape == (env.num_envs, 2) and np.abs(action).max() <= 1.0
        saturated += int((np.abs(action) > 0.999).sum())
        env.step(action)
        after = env.state
        assert np.abs(after.speed - before.speed).max() <= ENV.max_speed_increment + 1e-5
        assert np.abs(after.steer).max() <= ENV.max_steer + 1e-6
        lateral = after.speed**2 * np.abs(np.tan(after.steer)) / ENV.wheelbase
        longitudinal = (after.speed - before.speed) / 0.1
        worst = max(worst, float(np.hypot(lateral, longitudinal).max()))
    # longitudinal and lateral together inside the tracker's friction circle, up to float32 states, and so inside
    # the feasibility metric's limit
    assert worst <= TRACKER.max_acceleration * 1.01 and TRACKER.max_acceleration < EvalConfig().max_acceleration
    assert saturated > 0  # the bounds were actually tested: some steps asked for more than they allow


def test_tracker_follows_the_key_positions_it_is_given(scenes):
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    rollout = TrackerPredictor(TRACKER, ENV, RewardConfig(), RL).rollout(scenes, keys)
    at_keys = rollout.trajectories[:, 0, np.asarray(RL.key_steps) - 1]
    error = np.linalg.norm(at_keys - keys.calibrated[:, 0], axis=-1)
    assert np.median(error) < 0.5 and (error <= 2.0).mean() >= 0.95
    # and it does better than standing still or holding speed: the keys steer it
    hold = scenes[0].agents.position[keys.agent_index[keys.scene_index == 0], scenes[0].current_step]
    assert np.linalg.norm(hold[:, None] - keys.calibrated[keys.scene_index == 0, 0], axis=-1).mean() > error.mean()


def test_tracker_needs_the_bicycle_model():
    with pytest.raises(ValueError, match=r"env\.kinematics"):
        KeyTracker(EnvConfig(kinematics=False), TRACKER, 0.1)


def test_tracked_trajectories_are_feasible_by_construction_under_the_metric(scenes):
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    prediction = TrackerPredictor(TRACKER, ENV, RewardConfig(), RL).predict(scenes, keys)
    assert evaluate(prediction, scenes, EvalConfig())["feasible_rate"] == 1.0
