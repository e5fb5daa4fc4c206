"""A new reward term is one registered function plus one weight: the env, rollouts and PPO's logs pick it up."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from hybrid.config import register_configs, to_config
from hybrid.rl import reward
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.pool import build_pool
from hybrid.rl.ppo import train_policy
from hybrid.rl.rollout import TrackerPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from tests.cli import REPO
from tests.rl.scenes import DT, road_scene

register_configs()
# one episode (30 steps) ends inside the second of two rollouts
RL = RLConfig(total_timesteps=256, n_steps=16, num_envs=8, batch_size=64, n_epochs=1, train_fraction=1.0)
ENV = EnvConfig()
# unequal weights, a toy term among them and α < 1, so a dropped term, a swapped weight or a skipped mix shows
WEIGHTS = {"goal": 0.3, "smooth": 0.7, "collision": 0.9, "speed": 0.2}
ALPHA = 0.25


def _speed_penalty(env: SubSceneVecEnv) -> np.ndarray:
    return -env.state.speed / env.env_cfg.max_speed


@pytest.fixture
def speed_term() -> Iterator[None]:
    """The toy term "speed" (−speed / max speed), registered for one test."""
    reward.reward_term("speed")(_speed_penalty)
    yield
    del reward.TERMS["speed"]


def test_a_registered_term_is_weighted_into_the_total_and_mixed_over_the_group(speed_term):
    cfg = RewardConfig(weights=WEIGHTS, alpha=ALPHA, d_collision=1.5)
    scenes = [road_scene()]
    pool = build_pool(scenes, ground_truth_key_positions(scenes, RL.key_steps), ENV, RL)
    env = SubSceneVecEnv(pool, ENV, cfg, RL.key_steps, DT, int(pool.num_agents.sum()), seed=0, shuffle=False)
    env.reset()
    actions = np.random.default_rng(3).uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
    episode_speed = np.zeros(env.num_envs)
    for _ in range(max(RL.key_steps)):
        _, rewarded, done, infos = env.step(actions)
        if not done.any():  # the last step's auto-reset has replaced the state
            np.testing.assert_array_equal(env.last_terms["speed"], -env.state.speed / ENV.max_speed)
        assert [info["speed"] for info in infos] == env.last_terms["speed"].tolist()
        episode_speed += env.last_terms["speed"]
        # by hand: the weighted sum in the weights' order, then α·own + (1 − α)·mean over the slot's group
        own = sum(weight * env.last_terms[name].astype(np.float64) for name, weight in WEIGHTS.items())
        mean = np.array([own[env.slot_group == group].mean() for group in env.slot_group])
        np.testing.assert_allclose(rewarded, ALPHA * own + (1 - ALPHA) * mean, rtol=1e-6, atol=1e-7)
    assert done.all()
    np.testing.assert_allclose([info["episode"]["speed"] for info in infos], episode_speed, rtol=1e-12)


def test_a_term_and_its_weight_from_the_command_line_run_through_rollouts_and_ppo(speed_term, tmp_path: Path):
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        config = to_config(compose("config", overrides=["+reward.weights.speed=0.2", "reward.alpha=0.25"]))
    assert config.reward.weights == {"goal": 0.6, "smooth": 0.1, "collision": 0.5, "speed": 0.2}
    scenes = [road_scene()]
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    rollout = TrackerPredictor(TrackerConfig(), ENV, config.reward, RL).rollout(scenes, keys)
    assert list(rollout.reward_terms) == ["goal", "smooth", "collision", "speed"]
    assert (rollout.reward_terms["speed"] < 0).all()  # every agent drives

    logged: list[dict[str, float]] = []
    train_policy(
        scenes,
        None,
        PolicyConfig(name="mlp"),
        ENV,
        config.reward,
        RL,
        seed=0,
        out_dir=tmp_path,
        log_metrics=lambda metrics, _: logged.append(metrics),
        progress=False,
    )
    episodes = [metrics for metrics in logged if "rl/episode_reward" in metrics]
    assert episodes and all(metrics["rl/episode_speed"] < 0 for metrics in episodes)
    assert {"rl/episode_goal", "rl/episode_smooth", "rl/episode_collision"} <= set(episodes[-1])
