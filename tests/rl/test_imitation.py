import json

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from hybrid.core.validation import ConfigError
from hybrid.data.config import SyntheticConfig
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.imitate import main
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.imitation import (
    ImitationConfig,
    behaviour_clone,
    collect,
    deterministic_actions,
    warm_up_critic,
)
from hybrid.rl.pool import build_pool
from hybrid.rl.ppo import make_model
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.rl.tracker import KeyTracker
from tests.cli import TINY, TINY_RL

RL = RLConfig(n_steps=8, num_envs=16, batch_size=32)
ENV = EnvConfig(lookahead_steps=[1, 3, 6, 10])  # the path 6 steps ahead, where the tracker steers to, is observed
POLICY = PolicyConfig(dim=32, feedforward_dim=64, num_encoder_layers=1, num_decoder_layers=1)
SLOTS = 16


@pytest.fixture()
def setting():
    scenes = generate_scenes(SyntheticConfig(), 6, 30, 0.1, 3, 16)
    pool = build_pool(scenes, ground_truth_key_positions(scenes, RL.key_steps), ENV, RL)
    env = SubSceneVecEnv(pool, ENV, RewardConfig(), RL.key_steps, 0.1, SLOTS, 0, policy_cfg=POLICY)
    return env, KeyTracker(ENV, TrackerConfig(), 0.1), make_model(env, POLICY, RL, 0).policy


def imitation_error(policy, observations, labels) -> float:
    return float(np.mean((deterministic_actions(policy, observations) - labels) ** 2))


def test_collected_labels_are_the_trackers_actions_along_the_trackers_own_episode(setting):
    env, tracker, _ = setting
    env.seed(0)
    observation, motions, actions = env.reset(), [], []
    for _ in range(env.horizon):
        actions.append(tracker.act(env.state, env.key_path, env.t))
        motions.append(observation["motion"])
        observation, _, _, _ = env.step(actions[-1])
    env.seed(0)
    observations, labels = collect(env, tracker, episodes=1)
    np.testing.assert_array_equal(labels, np.concatenate(actions))
    np.testing.assert_array_equal(observations["motion"], np.concatenate(motions))
    assert {value.shape[0] for value in observations.values()} == {env.horizon * SLOTS}


def test_cloning_brings_the_policy_mean_near_the_trackers_actions_and_dagger_adds_the_policys_states(setting):
    env, tracker, policy = setting
    env.seed(0)
    demonstrations = collect(env, tracker, episodes=2)  # the first round's samples, collected again
    before = imitation_error(policy, *demonstrations)
    entries: list[dict[str, float]] = []
    cfg = ImitationConfig(rounds=2, epochs=25, batch_size=64, learning_rate=1e-3, episodes=2, dagger_episodes=1)
    env.seed(0)
    behaviour_clone(env, tracker, policy, cfg, seed=0, log_round=entries.append)
    assert imitation_error(policy, *demonstrations) < 0.6 * before
    per_episode = env.horizon * SLOTS
    assert [e["samples"] for e in entries] == [2 * per_episode, 3 * per_episode]
    assert not policy.training  # left in evaluation mode, as a rollout expects


def test_the_critic_warm_up_fits_the_value_head_to_the_returns_and_leaves_the_actor_as_it_was(setting):
    env, tracker, policy = setting
    behaviour_clone(env, tracker, policy, ImitationConfig(rounds=1, epochs=2, episodes=1), seed=0)
    env.seed(0)
    observations, _ = collect(env, tracker, episodes=1)
    actions = deterministic_actions(policy, observations)
    losses = []
    for epochs in (1, 20):  # fresh episodes each time, alike: the value head learns to predict their returns
        cfg = ImitationConfig(critic_episodes=2, critic_epochs=epochs, batch_size=64, learning_rate=1e-3)
        losses.append(warm_up_critic(env, policy, cfg, 0.95, torch.Generator().manual_seed(0)))
    assert losses[1] < 0.5 * losses[0]
    np.testing.assert_array_equal(deterministic_actions(policy, observations), actions)


def test_fits_are_reproducible_by_seed(setting):
    env, tracker, _ = setting
    weights = []
    for _ in range(2):
        policy = make_model(env, POLICY, RL, 0).policy
        env.seed(0)
        behaviour_clone(env, tracker, policy, ImitationConfig(rounds=1, epochs=1, episodes=1), seed=3)
        weights.append(torch.cat([p.detach().flatten() for p in policy.parameters()]))
    torch.testing.assert_close(weights[0], weights[1], rtol=0, atol=0)


def test_the_command_scores_every_phase_and_writes_its_record_and_a_loadable_policy(tmp_path, capsys):
    out = tmp_path / "imitation"
    job = [*TINY, *TINY_RL, f"data.cache_dir={tmp_path / 'data'}", "row=transformer_kin", "num_threads=1"]
    options = ["--rounds", "2", "--epochs", "1", "--episodes", "1", "--dagger-episodes", "1", "--critic-episodes", "1"]
    options += ["--finetune-steps", "64"]
    main([*options, "--val-scenes", "2", "--out", str(out), *job])
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    record = json.loads((out / "imitation.json").read_text())
    assert [e["phase"] for e in record["entries"]] == ["tracker", "initial", "clone", "clone", "critic", "ppo"]
    assert record["entries"] == printed
    assert record["entries"][-1]["timesteps"] == 64
    scored = [e for e in record["entries"] if e["phase"] != "critic"]
    assert all(np.isfinite(e["val_minADE"]) and 0 <= e["val_goal_reach_rate"] <= 1 for e in scored)
    weights = {"goal": 0.6, "smooth": 0.1, "collision": 0.5}  # the paper's (conf/reward/paper.yaml)
    for entry in scored:  # the return is the weighted sum of the terms' returns
        weighted = sum(weight * entry[f"val_{name}"] for name, weight in weights.items())
        assert entry["val_return"] == pytest.approx(weighted, rel=1e-5)
    assert record["imitation"]["rounds"] == 2 and record["overrides"] == job
    assert PPO.load(out / "policy.zip").num_timesteps == 64


def test_a_residual_policy_is_refused_naming_the_key(tmp_path):
    job = [*TINY, f"data.cache_dir={tmp_path / 'data'}", "row=transformer_kin_residual"]
    with pytest.raises(SystemExit) as exit_info:
        main(["--out", str(tmp_path / "out"), *job])
    assert exit_info.value.code == ConfigError.exit_code
