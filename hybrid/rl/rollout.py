"""Deterministic policy rollouts: one simulation per joint sample gives K trajectories per agent.

In joint sample r every agent of a scene heads for its rank-r key positions by probability
(`joint_mode_order`), and the agents of a group are simulated together, so joint sample r is the scene
future that `evaluate` scores for collisions and overlaps. Each trajectory is returned under its own mode
index, row-aligned with the key positions. Beyond the last key step, trajectories are
continued at the final velocity up to the scene's `num_future` steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy, MultiInputActorCriticPolicy

from hybrid.core.console import progress
from hybrid.core.prediction import KeyPositions, Prediction, joint_mode_order
from hybrid.data.scene import Scene
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv, action_space, observation_space
from hybrid.rl.policy import policy_kwargs
from hybrid.rl.pool import build_pool, scene_dt
from hybrid.rl.tracker import KeyTracker

_POLICY_CHUNK = 2048  # slots per policy forward, bounds the attention temporaries


@dataclass(frozen=True)
class RolloutResult:
    """What the rollout simulated, row-aligned with the `KeyPositions` it was given."""

    trajectories: np.ndarray  # [N, K, F, 2] world frame
    positions: np.ndarray  # [N, K, H, 2] simulated position after each episode step
    reward_terms: dict[str, np.ndarray]  # each term of `reward.weights` → [N, K, H] (unweighted) per step
    group: np.ndarray  # [N, K] int64 id of the simulated group (sub-scene partition) the agent was in
    probabilities: np.ndarray  # [N, K]
    scene_index: np.ndarray  # [N]
    agent_index: np.ndarray  # [N]
    share_pairs_together: float  # of the paper's sub-scene member pairs, the share simulated in one group

    def prediction(self) -> Prediction:
        return Prediction(
            trajectories=self.trajectories.astype(np.float32),
            probabilities=self.probabilities.astype(np.float32),
            scene_index=self.scene_index.astype(np.int64),
            agent_index=self.agent_index.astype(np.int64),
        )


class RLPredictor:
    """Drives every predicted agent through its key positions with a PPO policy (trained or not)."""

    def __init__(
        self,
        model_path: Path | str | None,
        policy_cfg: PolicyConfig,
        env_cfg: EnvConfig,
        reward_cfg: RewardConfig,
        rl_cfg: RLConfig,
        seed: int = 0,
        policy: ActorCriticPolicy | None = None,
        tracker_cfg: TrackerConfig | None = None,
    ) -> None:
        """`model_path` None with no `policy`: the initial weights of `seed`; a given `policy` is used as it is
        (training's checkpoint evaluations) and put back in training mode by its owner. `tracker_cfg` is the
        residual action's tracker (policy.action=residual)."""
        self.env_cfg, self.reward_cfg, self.rl_cfg, self.policy_cfg = env_cfg, reward_cfg, rl_cfg, policy_cfg
        self.tracker_cfg = tracker_cfg
        kind = f"rl_{policy_cfg.name}{'_kin' if env_cfg.kinematics else ''}"
        self.device = torch.device(rl_cfg.device)
        if policy is not None:
            self.policy: ActorCriticPolicy = policy
            self.name = kind
        elif model_path is None:
            torch.manual_seed(seed)
            self.policy = MultiInputActorCriticPolicy(
                observation_space(env_cfg),
                action_space(),
                lambda _: rl_cfg.learning_rate,
                **policy_kwargs(policy_cfg),
            ).to(self.device)
            self.name = f"{kind}_untrained"
        else:
            self.policy = PPO.load(str(model_path), device=self.device).policy
            self.name = kind
        self.policy.set_training_mode(False)

    @classmethod
    def untrained(
        cls,
        policy_cfg: PolicyConfig,
        env_cfg: EnvConfig,
        reward_cfg: RewardConfig,
        rl_cfg: RLConfig,
        seed: int = 0,
        tracker_cfg: TrackerConfig | None = None,
    ) -> RLPredictor:
        """The randomly initialised policy, for the "beats its own initialisation" check (with
        `policy.action=residual` it is about the tracker: the initial correction is near zero)."""
        return cls(None, policy_cfg, env_cfg, reward_cfg, rl_cfg, seed, tracker_cfg=tracker_cfg)

    def predict(self, scenes: list[Scene], key_positions: KeyPositions) -> Prediction:
        return self.rollout(scenes, key_positions).prediction()

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Deterministic actions [S, 2] for an observation batch, in chunks."""
        count = observation["motion"].shape[0]
        actions = np.empty((count, 2), np.float32)
        with torch.inference_mode():
            for lo in range(0, count, _POLICY_CHUNK):
                chunk = {
                    key: torch.as_tensor(value[lo : lo + _POLICY_CHUNK], device=self.device)
                    for key, value in observation.items()
                }
                mean = self.policy.get_distribution(chunk).get_actions(deterministic=True)
                actions[lo : lo + _POLICY_CHUNK] = mean.cpu().numpy()
        return np.clip(actions, -1.0, 1.0)

    def rollout(self, scenes: list[Scene], key_positions: KeyPositions, label: str | None = None) -> RolloutResult:
        """Every mode of every agent driven by the policy; with a `label`, a progress bar of that name
        counts the simulated steps (modes × horizon)."""
        return simulate(
            scenes,
            key_positions,
            self.env_cfg,
            self.reward_cfg,
            self.rl_cfg,
            lambda _, obs: self.act(obs),
            label,
            policy_cfg=self.policy_cfg,
            tracker_cfg=self.tracker_cfg,
        )


class TrackerPredictor:
    """The non-learned reference: every agent driven by `KeyTracker` through the same env and rollout as the
    policy (rows `tracker` on ground-truth keys, `dl_tracker` on calibrated DL keys)."""

    name = "tracker"

    def __init__(self, tracker_cfg: TrackerConfig, env_cfg: EnvConfig, reward_cfg: RewardConfig, rl_cfg: RLConfig):
        self.tracker_cfg, self.env_cfg, self.reward_cfg, self.rl_cfg = tracker_cfg, env_cfg, reward_cfg, rl_cfg

    def predict(self, scenes: list[Scene], key_positions: KeyPositions) -> Prediction:
        return self.rollout(scenes, key_positions).prediction()

    def rollout(self, scenes: list[Scene], key_positions: KeyPositions, label: str | None = None) -> RolloutResult:
        tracker = KeyTracker(self.env_cfg, self.tracker_cfg, scene_dt(scenes))

        def act(env: SubSceneVecEnv, _: dict[str, np.ndarray]) -> np.ndarray:
            return tracker.act(env.state, env.key_path, env.t)

        return simulate(scenes, key_positions, self.env_cfg, self.reward_cfg, self.rl_cfg, act, label)


Actor = Callable[[SubSceneVecEnv, dict[str, np.ndarray]], np.ndarray]


def simulate(
    scenes: list[Scene],
    key_positions: KeyPositions,
    env_cfg: EnvConfig,
    reward_cfg: RewardConfig,
    rl_cfg: RLConfig,
    act: Actor,
    label: str | None = None,
    policy_cfg: PolicyConfig | None = None,
    tracker_cfg: TrackerConfig | None = None,
) -> RolloutResult:
    """Every mode of every agent driven by `act(env, observation)` -> actions [S, 2]; with a `label`, a
    progress bar of that name counts the simulated steps (modes × horizon). `policy_cfg` says how the env
    reads the actions (`policy.action`: direct, or a residual on the `tracker_cfg` tracker); None: direct."""
    futures = {scene.num_future for scene in scenes}
    if len(futures) != 1:
        raise ValueError(f"scenes mix horizons num_future = {sorted(futures)}; a Prediction needs one")
    num_future, dt = futures.pop(), scene_dt(scenes)
    count, num_modes = key_positions.calibrated.shape[:2]
    horizon = int(np.max(rl_cfg.key_steps))
    positions = np.full((count, num_modes, horizon, 2), np.nan, np.float32)
    terms = {name: np.zeros((count, num_modes, horizon), np.float32) for name in reward_cfg.weights}
    velocity = np.zeros((count, num_modes, 2), np.float32)
    group = np.full((count, num_modes), -1, np.int64)
    next_group, together, pairs = 0, 0, 0
    order = joint_mode_order(key_positions.probabilities)
    bar = progress(desc=label or "RL rollouts", total=num_modes * horizon, unit="step", enabled=label is not None)
    for rank in range(num_modes):
        pool = build_pool(scenes, key_positions, env_cfg, rl_cfg, ranks=[rank])
        together, pairs = together + int(pool.pairs_together.sum()), pairs + int(pool.pairs_total.sum())
        num_slots = int(pool.num_agents.sum())
        env = SubSceneVecEnv(
            pool,
            env_cfg,
            reward_cfg,
            rl_cfg.key_steps,
            dt,
            num_slots,
            seed=0,
            shuffle=False,
            policy_cfg=policy_cfg,
            tracker_cfg=tracker_cfg,
        )
        observation = env.reset()
        rows = pool.rows[env.slot_pool, env.slot_member]
        mode = order[rows, rank]  # each row's rank-r mode
        group[rows, mode] = next_group + env.slot_group
        next_group += env.num_groups
        for step in range(horizon):
            env.advance(act(env, observation))
            if step + 1 < horizon:  # no observation, infos or auto-reset after the last step: nothing reads them
                observation = env.observe()
            positions[rows, mode, step] = env.last_positions
            for name, values in env.last_terms.items():
                terms[name][rows, mode, step] = values
            bar.update()
        velocity[rows, mode] = env.last_velocities
    bar.close()
    if np.isnan(positions).any():
        raise ValueError("some key-position rows were not simulated (their scene index is out of range)")
    extra = np.arange(1, num_future - horizon + 1, dtype=np.float32) * dt
    continued = positions[:, :, -1:] + extra[None, None, :, None] * velocity[:, :, None]
    trajectories = np.concatenate([positions, continued], axis=2)[:, :, :num_future]
    return RolloutResult(
        trajectories=trajectories,
        positions=positions,
        reward_terms=terms,
        group=group,
        probabilities=key_positions.probabilities,
        scene_index=key_positions.scene_index,
        agent_index=key_positions.agent_index,
        share_pairs_together=1.0 if pairs == 0 else together / pairs,
    )
