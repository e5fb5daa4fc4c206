"""PPO training of the shared sub-scene policy (Stable-Baselines3) on a fraction of the training scenes."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from hybrid.data.scene import Scene
from hybrid.eval.prediction import KeyPositions
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import REWARD_TERMS, SubSceneVecEnv
from hybrid.rl.policy import policy_kwargs
from hybrid.rl.pool import build_pool
from hybrid.rl.subscene import ground_truth_key_positions

MetricsLogger = Callable[[dict[str, float], int], None]
MODEL_FILE = "policy.zip"
CHECKPOINT_FILE = "checkpoint.zip"  # the model mid-training; a rerun in the same out_dir resumes from it


class MetricsCallback(BaseCallback):
    """Logs one batch of metrics per rollout: episode reward and its parts, PPO losses, entropy, throughput."""

    def __init__(self, log_metrics: MetricsLogger | None) -> None:
        super().__init__()
        self.log_metrics = log_metrics
        self.episodes: list[dict[str, float]] = []
        self.started = time.perf_counter()
        self.first_step = 0  # a resumed model starts counting from its checkpoint
        self.pending: dict[str, float] = {}

    def _on_training_start(self) -> None:
        self.started = time.perf_counter()
        self.first_step = self.num_timesteps

    def _on_step(self) -> bool:
        if self.locals["dones"].any():
            self.episodes.extend(info["episode"] for info in self.locals["infos"] if "episode" in info)
        return True

    def _on_rollout_start(self) -> None:
        self._flush()  # the losses of the update that just ran are in the logger now

    def _on_rollout_end(self) -> None:
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        metrics = {"rl/agent_steps_per_s": (self.num_timesteps - self.first_step) / elapsed}
        if self.episodes:
            metrics["rl/episode_reward"] = float(np.mean([e["r"] for e in self.episodes]))
            for term in REWARD_TERMS:
                metrics[f"rl/episode_{term}"] = float(np.mean([e[term] for e in self.episodes]))
            self.episodes = []
        self.pending = metrics

    def _on_training_end(self) -> None:
        self._flush()

    def _flush(self) -> None:
        if not self.pending:
            return
        losses = {
            f"rl/{key.removeprefix('train/')}": float(value)
            for key, value in self.model.logger.name_to_value.items()
            if key.startswith("train/")
        }
        if self.log_metrics is not None:
            self.log_metrics({**self.pending, **losses}, self.num_timesteps)
        self.pending = {}


class CheckpointCallback(BaseCallback):
    """Saves the model every `every` rollouts, at the start of a rollout: every step counted in
    `num_timesteps` has then been trained on, so a resumed run neither repeats nor skips an update."""

    def __init__(self, path: Path, every: int) -> None:
        super().__init__()
        self.path = path
        self.every = every
        self.rollouts = 0

    def _on_rollout_start(self) -> None:
        if self.rollouts > 0 and self.rollouts % self.every == 0:
            save_atomically(self.model, self.path)
        self.rollouts += 1

    def _on_step(self) -> bool:
        return True


def save_atomically(model: PPO, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f"{path.stem}.tmp.zip")
    model.save(temporary)
    os.replace(temporary, path)


def training_pool_scenes(scenes: list[Scene], fraction: float, seed: int) -> np.ndarray:
    """Indices of the `rl.train_fraction` share of the scenes that make the training pool (at least one)."""
    count = max(1, round(fraction * len(scenes)))
    return np.sort(np.random.default_rng(seed).choice(len(scenes), size=count, replace=False))


def select_scenes(key_positions: KeyPositions, chosen: np.ndarray) -> KeyPositions:
    """The rows of `chosen` scenes, with scene indices renumbered to positions in `chosen`."""
    renumber = np.full(int(max(key_positions.scene_index.max(initial=0), chosen.max(initial=0))) + 1, -1)
    renumber[chosen] = np.arange(len(chosen))
    rows = np.flatnonzero(renumber[key_positions.scene_index] >= 0)
    return KeyPositions(
        raw=key_positions.raw[rows],
        calibrated=key_positions.calibrated[rows],
        probabilities=key_positions.probabilities[rows],
        scene_index=renumber[key_positions.scene_index[rows]],
        agent_index=key_positions.agent_index[rows],
        steps=key_positions.steps,
    )


def scene_dt(scenes: list[Scene]) -> float:
    rates = {scene.dt for scene in scenes}
    if len(rates) != 1:
        raise ValueError(f"scenes mix sampling intervals {sorted(rates)}; the env needs one dt")
    return rates.pop()


def make_model(env: SubSceneVecEnv, policy_cfg: PolicyConfig, rl_cfg: RLConfig, seed: int) -> PPO:
    return PPO(
        "MultiInputPolicy",
        env,
        learning_rate=rl_cfg.learning_rate,
        n_steps=rl_cfg.n_steps,
        batch_size=rl_cfg.batch_size,
        n_epochs=rl_cfg.n_epochs,
        gamma=rl_cfg.gamma,
        gae_lambda=rl_cfg.gae_lambda,
        clip_range=rl_cfg.clip_range,
        ent_coef=rl_cfg.ent_coef,
        vf_coef=rl_cfg.vf_coef,
        max_grad_norm=rl_cfg.max_grad_norm,
        policy_kwargs=policy_kwargs(policy_cfg),
        seed=seed,
        device="cpu",
        verbose=0,
    )


def train_policy(
    scenes: list[Scene],
    key_positions: KeyPositions | None,
    policy_cfg: PolicyConfig,
    env_cfg: EnvConfig,
    reward_cfg: RewardConfig,
    rl_cfg: RLConfig,
    seed: int,
    out_dir: Path,
    log_metrics: MetricsLogger | None = None,
    progress: bool = True,
    checkpoint_every: int = 5,
    tracker_cfg: TrackerConfig | None = None,
) -> Path:
    """Train PPO on sub-scenes of `rl.train_fraction` of `scenes`; returns the saved model zip.

    `key_positions=None` builds the episodes from the ground-truth key positions (the paper's setting).
    Every `checkpoint_every` rollouts the model is saved to `out_dir/checkpoint.zip`; a call that
    finds one resumes from it (the environment's random stream restarts, so a resumed run is not
    bit-identical to an uninterrupted one). `tracker_cfg` is the tracker of `policy.action=residual`.
    """
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every = {checkpoint_every} must be at least 1 rollout")
    torch.set_num_threads(rl_cfg.num_threads)
    chosen = training_pool_scenes(scenes, rl_cfg.train_fraction, seed)
    pool_scenes = [scenes[i] for i in chosen]
    if key_positions is None:
        pool_keys = ground_truth_key_positions(pool_scenes, rl_cfg.key_steps)
    else:
        pool_keys = select_scenes(key_positions, chosen)
    pool = build_pool(pool_scenes, pool_keys, env_cfg, rl_cfg)
    dt = scene_dt(pool_scenes)
    env = SubSceneVecEnv(
        pool,
        env_cfg,
        reward_cfg,
        rl_cfg.key_steps,
        dt,
        rl_cfg.num_envs,
        seed,
        policy_cfg=policy_cfg,
        tracker_cfg=tracker_cfg,
    )
    out_dir = Path(out_dir)
    checkpoint = out_dir / CHECKPOINT_FILE
    resumed = checkpoint.exists()
    if resumed:  # a killed run left it: continue its timestep count and optimiser state
        model = PPO.load(checkpoint, env=env, device="cpu")
        remaining = max(rl_cfg.total_timesteps - model.num_timesteps, 0)
    else:
        model = make_model(env, policy_cfg, rl_cfg, seed)
        remaining = rl_cfg.total_timesteps
    callbacks = [MetricsCallback(log_metrics), CheckpointCallback(checkpoint, checkpoint_every)]
    model.learn(remaining, callback=callbacks, progress_bar=progress, reset_num_timesteps=not resumed)
    path = out_dir / MODEL_FILE
    save_atomically(model, path)
    checkpoint.unlink(missing_ok=True)
    return path
