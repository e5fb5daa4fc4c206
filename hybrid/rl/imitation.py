"""Behaviour cloning of the kinematic tracker into a policy, with DAgger (Ross et al., 2011).

The question it answers: can the paper's direct-action policy, from what it observes, represent the controller
that reaches minADE ~0.23 m on the same ground-truth keys where PPO ends near 1.1 m? If a cloned policy gets
close to the tracker, the policy class and its observation are not what limits PPO; if it does not, they are.

Collect (observation, tracker action) pairs on the env's slots while the tracker drives, fit the policy's
Gaussian mean to the tracker's action (mean squared error, the action's log-std untouched), then let the fitted
policy drive, label the states it visits with the tracker's action, add them and refit: the policy learns to
recover from its own mistakes, not only to follow the tracker's states.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy

from hybrid.core.validation import check_range
from hybrid.data.scene import Scene
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.pool import build_pool, scene_dt
from hybrid.rl.ppo import HybridPPO, make_model, training_pool_scenes
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.rl.tracker import KeyTracker

Observations = dict[str, np.ndarray]
RoundLogger = Callable[[dict[str, float]], None]  # one entry per fit: round, samples, loss, fit_seconds


@dataclass
class ImitationConfig:
    """:param rounds: fits; every fit after the first adds the states the current policy visits (DAgger)
    :param epochs: passes over the aggregated samples per fit
    :param batch_size: samples per optimiser step
    :param learning_rate: Adam's, a fresh optimiser per fit
    :param episodes: tracker-driven episodes of the first dataset (each: every slot of the env for the horizon)
    :param dagger_episodes: policy-driven episodes labelled and added after each fit
    :param critic_episodes: episodes of the cloned policy whose returns the value head is fitted to before PPO
        fine-tunes it (`warm_up_critic`; 0: none, PPO starts from the initial value head)
    :param critic_epochs: passes over those episodes
    """

    rounds: int = 4  # the fit on the tracker's states, then 3 DAgger rounds (README: the error stops falling)
    epochs: int = 3
    batch_size: int = 256
    learning_rate: float = 3e-4
    episodes: int = 40  # 76,800 samples on the default profile's 64 slots and 30 steps
    dagger_episodes: int = 20
    critic_episodes: int = 0
    critic_epochs: int = 5

    def __post_init__(self) -> None:
        for name in ("rounds", "epochs", "batch_size", "episodes", "dagger_episodes", "critic_epochs"):
            check_range(f"imitation.{name}", getattr(self, name), 1, 1_000_000)
        check_range("imitation.critic_episodes", self.critic_episodes, 0, 1_000_000)
        check_range("imitation.learning_rate", self.learning_rate, 1e-8, 1.0)


def training_setup(
    scenes: list[Scene],
    policy_cfg: PolicyConfig,
    env_cfg: EnvConfig,
    reward_cfg: RewardConfig,
    rl_cfg: RLConfig,
    tracker_cfg: TrackerConfig,
    seed: int,
) -> tuple[SubSceneVecEnv, KeyTracker, HybridPPO]:
    """PPO's own training env (the `rl.train_fraction` pool of `scenes` with ground-truth keys, the same slots
    and packings as `hybrid.rl.ppo.train_policy`), the tracker on its time step, and the row's initial model:
    a clone and PPO start from the same weights and learn on the same sub-scenes."""
    pool_scenes = [scenes[i] for i in training_pool_scenes(scenes, rl_cfg.train_fraction, seed)]
    pool = build_pool(pool_scenes, ground_truth_key_positions(pool_scenes, rl_cfg.key_steps), env_cfg, rl_cfg)
    dt = scene_dt(pool_scenes)
    env = SubSceneVecEnv(pool, env_cfg, reward_cfg, rl_cfg.key_steps, dt, rl_cfg.num_envs, seed, policy_cfg=policy_cfg)
    return env, KeyTracker(env_cfg, tracker_cfg, dt), make_model(env, policy_cfg, rl_cfg, seed)


def deterministic_actions(policy: ActorCriticPolicy, observation: Observations) -> np.ndarray:
    """The policy's mean actions [S, 2], clipped to the env's [-1, 1] as a rollout clips them."""
    with torch.no_grad():
        tensors = {key: torch.as_tensor(value, device=policy.device) for key, value in observation.items()}
        actions = policy.get_distribution(tensors).get_actions(deterministic=True)
    return np.clip(actions.cpu().numpy(), -1.0, 1.0)


def collect(
    env: SubSceneVecEnv, tracker: KeyTracker, episodes: int, policy: ActorCriticPolicy | None = None
) -> tuple[Observations, np.ndarray]:
    """The observations of `episodes` episodes of every slot, each labelled with the tracker's action there.
    The tracker drives (`policy` None) or the policy does (DAgger): the labels are the tracker's either way."""
    observations: list[Observations] = []
    labels: list[np.ndarray] = []
    observation = env.reset()
    for _ in range(episodes * env.horizon):
        label = tracker.act(env.state, env.key_path, env.t)  # the tracker row's path (hybrid/rl/rollout.py)
        observations.append(observation)
        labels.append(label)
        action = label if policy is None else deterministic_actions(policy, observation)
        observation, _, _, _ = env.step(action)
    stacked = {key: np.concatenate([o[key] for o in observations]) for key in observations[0]}
    return stacked, np.concatenate(labels)


def fit_mean(
    policy: ActorCriticPolicy,
    observations: Observations,
    labels: np.ndarray,
    cfg: ImitationConfig,
    generator: torch.Generator,
) -> float:
    """Regress the policy's action mean on `labels` for `cfg.epochs` passes; the last pass's mean loss."""

    def mean(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return policy.get_distribution(batch).distribution.mean

    return _regress(policy, policy.parameters(), mean, observations, labels, cfg.epochs, cfg, generator)


def _regress(
    policy: ActorCriticPolicy,
    parameters: Iterable[torch.nn.Parameter],
    predict: Callable[[dict[str, torch.Tensor]], torch.Tensor],
    observations: Observations,
    targets: np.ndarray,
    epochs: int,
    cfg: ImitationConfig,
    generator: torch.Generator,
) -> float:
    """Fit `predict(observations)` to `targets` (mean squared error) with a fresh Adam over `parameters`, in
    minibatches of `cfg.batch_size` ordered by `generator`; the last pass's mean loss."""
    policy.set_training_mode(True)
    optimiser = torch.optim.Adam(parameters, lr=cfg.learning_rate)
    tensors = {key: torch.as_tensor(value, device=policy.device) for key, value in observations.items()}
    target = torch.as_tensor(targets, device=policy.device)
    losses: list[torch.Tensor] = []
    for _ in range(epochs):
        losses = []
        for index in torch.randperm(len(target), generator=generator).split(cfg.batch_size):
            index = index.to(policy.device)
            loss = F.mse_loss(predict({key: value[index] for key, value in tensors.items()}), target[index])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(loss.detach())
    policy.set_training_mode(False)
    return float(torch.stack(losses).mean())


def behaviour_clone(
    env: SubSceneVecEnv,
    tracker: KeyTracker,
    policy: ActorCriticPolicy,
    cfg: ImitationConfig,
    seed: int,
    after_round: Callable[[int], dict[str, float]] | None = None,
    log_round: RoundLogger | None = None,
) -> None:
    """Fit `policy` to `tracker` on `env` for `cfg.rounds` DAgger rounds, in place. `after_round(r)` (e.g. a
    val score of the policy) is merged into round r's entry for `log_round`. `seed` orders the minibatches; the
    env's own seed its episodes."""
    generator = torch.Generator().manual_seed(seed)
    observations, labels = collect(env, tracker, cfg.episodes)
    for round_ in range(cfg.rounds):
        started = time.perf_counter()
        loss = fit_mean(policy, observations, labels, cfg, generator)
        entry = {"round": float(round_), "samples": float(len(labels)), "loss": loss}
        entry["fit_seconds"] = time.perf_counter() - started
        if after_round is not None:
            entry |= after_round(round_)
        if log_round is not None:
            log_round(entry)
        if round_ + 1 < cfg.rounds:
            more, more_labels = collect(env, tracker, cfg.dagger_episodes, policy)
            observations = {key: np.concatenate([observations[key], more[key]]) for key in observations}
            labels = np.concatenate([labels, more_labels])


def warm_up_critic(
    env: SubSceneVecEnv, policy: ActorCriticPolicy, cfg: ImitationConfig, gamma: float, generator: torch.Generator
) -> float:
    """Fit the value head to the discounted returns of `cfg.critic_episodes` episodes of the policy as PPO runs
    it (actions sampled), leaving the actor and the shared features as they are: PPO's first advantages then
    rate the cloned policy's actions instead of coming from a random critic. Returns the last pass's mean loss.

    An episode ends at the horizon without bootstrapping, as SB3 treats the env's episode end."""
    observations: list[Observations] = []
    rewards: list[np.ndarray] = []
    observation = env.reset()
    for _ in range(cfg.critic_episodes * env.horizon):
        with torch.no_grad():
            tensors = {key: torch.as_tensor(value, device=policy.device) for key, value in observation.items()}
            action = policy.get_distribution(tensors).get_actions(deterministic=False).cpu().numpy()
        observations.append(observation)
        observation, reward, _, _ = env.step(np.clip(action, -1.0, 1.0))
        rewards.append(reward)
    returns = np.empty((len(rewards), env.num_envs), np.float32)
    following = np.zeros(env.num_envs, np.float32)
    for step in reversed(range(len(rewards))):
        if (step + 1) % env.horizon == 0:  # every slot's episode ends together
            following[:] = 0.0
        following = rewards[step] + gamma * following
        returns[step] = following
    stacked = {key: np.concatenate([o[key] for o in observations]) for key in observations[0]}
    critic = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]

    def value(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return policy.predict_values(batch).flatten()

    return _regress(policy, critic, value, stacked, returns.reshape(-1), cfg.critic_epochs, cfg, generator)
