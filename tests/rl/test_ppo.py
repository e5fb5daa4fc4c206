import dataclasses

import numpy as np
import pytest
import torch

from hybrid.core import console
from hybrid.core.console import PROGRESS_ENV
from hybrid.core.validation import ConfigError
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig
from hybrid.rl.env import observation_space
from hybrid.rl.policy import SubSceneTransformer
from hybrid.rl.ppo import train_policy
from hybrid.rl.rollout import RLPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from tests.rl.scenes import NUM_FUTURE, make_scene, road_scene, speed_change_scenes

ENV, REWARD = EnvConfig(), RewardConfig()
TINY = RLConfig(total_timesteps=256, n_steps=16, num_envs=8, batch_size=64, n_epochs=2, train_fraction=1.0)


def _random_observation(batch: int) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    space = observation_space(ENV)
    return {key: torch.randn(batch, *box.shape, generator=generator) for key, box in space.spaces.items()}


@pytest.mark.parametrize("lane_tokens", ["lane", "node"])
def test_transformer_ignores_padded_context_and_survives_an_empty_one(lane_tokens):
    torch.manual_seed(0)
    extractor = SubSceneTransformer(observation_space(ENV), lane_tokens=lane_tokens).eval()
    observation = _random_observation(4)
    observation["lanes_mask"] = torch.tensor([[1.0] * 3 + [0.0] * 5] * 4)
    observation["agents_mask"] = torch.tensor([[1.0] * 2 + [0.0] * 6] * 4)
    observation["lanes_mask"][3], observation["agents_mask"][3] = 0.0, 0.0  # nothing around agent 3
    garbage = {key: value.clone() for key, value in observation.items()}
    garbage["lanes"][:, 3:] = 1e3 * torch.randn_like(garbage["lanes"][:, 3:])
    garbage["agents"][:, 2:] = -1e3
    garbage["lanes"][3], garbage["agents"][3] = 7.0, 7.0
    with torch.inference_mode():
        clean, noisy = extractor(observation), extractor(garbage)
    assert torch.isfinite(clean).all()
    torch.testing.assert_close(clean, noisy)


@pytest.mark.parametrize("name", ["transformer", "mlp"])
def test_ppo_trains_saves_and_rolls_out(tmp_path, name, monkeypatch, capsys):
    monkeypatch.setenv(PROGRESS_ENV, "1")  # the bars, off a terminal, and at once
    monkeypatch.setattr(console, "PROGRESS_DELAY_S", 0.0)
    scenes = [road_scene()]
    logged = []
    policy_cfg = PolicyConfig(name=name)
    path = train_policy(
        scenes,
        None,
        policy_cfg,
        ENV,
        REWARD,
        TINY,
        seed=0,
        out_dir=tmp_path,
        log_metrics=lambda metrics, step: logged.append((step, metrics)),
        label=f"PPO {name}/seed0",
    )
    assert f"PPO {name}/seed0: 100%|██████████| 256/256" in capsys.readouterr().err  # labelled, counts agent-steps
    assert path.exists() and path.suffix == ".zip" and not list(tmp_path.glob("*.tmp*"))
    assert len(logged) == 2 and logged[-1][0] == 256
    assert {
        "rl/episode_reward",
        "rl/episode_goal",
        "rl/episode_smooth",
        "rl/episode_collision",
        "rl/agent_steps_per_s",
        "rl/value_loss",
        "rl/entropy_loss",
    } <= set(logged[-1][1])

    keys = ground_truth_key_positions(scenes, TINY.key_steps)
    shifted = keys.calibrated + np.array([0.0, 1.0], np.float32)  # a second mode, one metre to the left
    two_modes = dataclasses.replace(
        keys,
        raw=np.concatenate([keys.raw, shifted], axis=1),
        calibrated=np.concatenate([keys.calibrated, shifted], axis=1),
        probabilities=np.array([[0.7, 0.3]] * len(keys.agent_index), np.float32),
    )
    predictor = RLPredictor(path, policy_cfg, ENV, REWARD, TINY)
    result = predictor.rollout(scenes, two_modes, "RL rollouts test")
    assert "RL rollouts test: 100%|" in capsys.readouterr().err
    assert result.trajectories.shape == (5, 2, NUM_FUTURE, 2) and np.isfinite(result.trajectories).all()
    assert list(result.reward_terms) == ["goal", "smooth", "collision"]
    assert all(terms.shape == (5, 2, max(TINY.key_steps)) for terms in result.reward_terms.values())
    assert (result.group[:, 0] == result.group[0, 0]).sum() == 4  # agents 0, 1, 2, 4 share a group
    prediction = predictor.predict(scenes, two_modes)
    np.testing.assert_allclose(prediction.probabilities, two_modes.probabilities)
    np.testing.assert_array_equal(prediction.agent_index, keys.agent_index)
    np.testing.assert_allclose(prediction.trajectories, result.trajectories)  # deterministic
    assert not np.allclose(prediction.trajectories[:, 0], prediction.trajectories[:, 1])


def test_untrained_predictor_is_seeded_and_map_free_safe():
    scene = road_scene()
    scene = scene.__class__(**{**scene.__dict__, "lanes": scene.lanes.empty(scene.num_steps), "drivable_area": None})
    lonely = make_scene(np.array([[0.0, 0.0]]), np.array([[5.0, 0.0]]), None, "lonely")
    scenes = [scene, lonely]
    keys = ground_truth_key_positions(scenes, TINY.key_steps)
    first = RLPredictor.untrained(PolicyConfig(), ENV, REWARD, TINY, seed=3)
    second = RLPredictor.untrained(PolicyConfig(), ENV, REWARD, TINY, seed=3)
    assert first.name == "rl_transformer_kin_untrained"
    a, b = first.predict(scenes, keys), second.predict(scenes, keys)
    assert a.trajectories.shape == (6, 1, NUM_FUTURE, 2) and np.isfinite(a.trajectories).all()
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    other = RLPredictor.untrained(PolicyConfig(), ENV, REWARD, TINY, seed=4).predict(scenes, keys)
    assert np.abs(other.trajectories - a.trajectories).max() > 0.1  # the seed draws the initial weights


@pytest.mark.slow
def test_ppo_learns_to_match_a_changed_speed_with_the_time_aware_goal(tmp_path):
    """The learning machinery end to end (env, policy, PPO, rollout) on a task with a known answer:
    each agent must speed up or slow down to meet its key positions; holding speed misses them."""
    train, val = speed_change_scenes(300, seed=1), speed_change_scenes(100, seed=2)
    reward_cfg = RewardConfig(goal_form="interpolated", goal_sigma=2.0, weights={"goal": 0.6}, alpha=1.0)
    rl_cfg = RLConfig(
        train_fraction=1.0,
        total_timesteps=100_000,
        n_steps=32,
        num_envs=64,
        batch_size=64,
        n_epochs=10,
        learning_rate=3e-4,
    )
    policy_cfg = PolicyConfig(name="mlp")
    model = train_policy(train, None, policy_cfg, ENV, reward_cfg, rl_cfg, seed=0, out_dir=tmp_path, progress=False)
    keys = ground_truth_key_positions(val, rl_cfg.key_steps)
    last_key = rl_cfg.key_steps[-1] - 1

    def final_key_error(predictor: RLPredictor) -> float:
        positions = predictor.rollout(val, keys).positions[:, 0, last_key]
        return float(np.linalg.norm(positions - keys.calibrated[:, 0, -1], axis=-1).mean())

    untrained = final_key_error(RLPredictor.untrained(policy_cfg, ENV, reward_cfg, rl_cfg))
    trained = final_key_error(RLPredictor(model, policy_cfg, ENV, reward_cfg, rl_cfg))
    assert trained < 0.9 * untrained, (trained, untrained)


@pytest.mark.parametrize("lane_tokens", ["lane", "node"])
def test_lean_forward_computes_what_the_transformer_modules_compute(lane_tokens):
    """The functional forward must be the same function of the same parameters, gradients included."""
    torch.manual_seed(0)
    modules = SubSceneTransformer(observation_space(ENV), lane_tokens=lane_tokens, lean_forward=False)
    lean = SubSceneTransformer(observation_space(ENV), lane_tokens=lane_tokens, lean_forward=True)
    lean.load_state_dict(modules.state_dict())
    observation = _random_observation(6)
    observation["lanes_mask"] = (torch.rand(6, ENV.max_lanes) > 0.4).float()
    observation["agents_mask"] = (torch.rand(6, ENV.max_agents) > 0.5).float()
    observation["lanes_mask"][0], observation["agents_mask"][0] = 0.0, 0.0  # only the empty token
    reference, output = modules(observation), lean(observation)
    torch.testing.assert_close(output, reference, atol=1e-5, rtol=1e-5)
    reference.square().sum().backward()
    output.square().sum().backward()
    for (name, a), b in zip(modules.named_parameters(), lean.parameters(), strict=True):
        if a.grad is not None:
            torch.testing.assert_close(b.grad, a.grad, atol=1e-5, rtol=1e-4, msg=name)


def _trained_parameters(tmp_path, rl_cfg: RLConfig, policy_cfg: PolicyConfig, **kwargs) -> torch.Tensor:
    path = train_policy(
        [road_scene()], None, policy_cfg, ENV, REWARD, rl_cfg, seed=0, out_dir=tmp_path, progress=False, **kwargs
    )
    policy = RLPredictor(path, policy_cfg, ENV, REWARD, rl_cfg).policy
    return torch.cat([p.detach().flatten() for p in policy.parameters()])


def test_lean_update_trains_what_sb3s_update_trains(tmp_path):
    """Same draws, same losses, same optimiser steps: the parameters after training agree to rounding."""
    policy_cfg = PolicyConfig(lean_forward=False)
    sb3 = _trained_parameters(tmp_path / "sb3", dataclasses.replace(TINY, update="sb3"), policy_cfg)
    lean = _trained_parameters(tmp_path / "lean", dataclasses.replace(TINY, update="lean"), policy_cfg)
    initial = torch.cat(
        [p.detach().flatten() for p in RLPredictor.untrained(policy_cfg, ENV, REWARD, TINY).policy.parameters()]
    )
    assert not torch.allclose(sb3, initial)  # it trained
    torch.testing.assert_close(lean, sb3, atol=1e-5, rtol=1e-4)


def test_bf16_update_trains_to_finite_weights(tmp_path):
    trained = _trained_parameters(tmp_path, dataclasses.replace(TINY, precision="bf16"), PolicyConfig())
    assert torch.isfinite(trained).all()


def test_checkpoint_evaluations_log_on_their_grid_and_leave_training_unchanged(tmp_path):
    rl_cfg = dataclasses.replace(TINY, checkpoint_eval_every=128)  # rollouts of 16 × 8 = 128 agent-steps
    logged, seen = [], []

    def evaluate(policy) -> float:
        seen.append(policy.training)
        return 1.5 + len(seen)

    def log(metrics, step):
        logged.append((step, metrics))

    with_evaluations = _trained_parameters(
        tmp_path / "a", rl_cfg, PolicyConfig(), evaluate_checkpoint=evaluate, log_metrics=log
    )
    checkpoints = [(step, m["checkpoint_val_minADE"]) for step, m in logged if "checkpoint_val_minADE" in m]
    assert checkpoints == [(128, 2.5), (256, 3.5)] and seen == [False, False]
    without = _trained_parameters(tmp_path / "b", rl_cfg, PolicyConfig())
    torch.testing.assert_close(with_evaluations, without, atol=0, rtol=0)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"update": "sb3", "precision": "bf16"}, "rl.precision"),
        ({"device": "gpu0"}, "rl.device"),
        ({"update": "fast"}, "rl.update"),
        ({"checkpoint_eval_every": -1}, "rl.checkpoint_eval_every"),
    ],
)
def test_rl_config_rejects_what_the_update_cannot_run(overrides, message):
    with pytest.raises(ConfigError, match=message):
        RLConfig(**overrides)
