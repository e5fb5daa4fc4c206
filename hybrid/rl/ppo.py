"""PPO training of the shared sub-scene policy (Stable-Baselines3) on a fraction of the training scenes.

`HybridPPO` is SB3's PPO with its own update (`rl.update=lean`, default): the rollout buffer becomes
flat tensors once per rollout, each minibatch is one index into them, the Gaussian log-likelihood and
entropy are computed in closed form (SB3's formulas, without a torch.distributions object per
minibatch) and the loss statistics stay tensors until the update ends (no `.item()` per minibatch).
The math is SB3's PPO.train (clipped surrogate, unclipped value loss, per-minibatch advantage
normalisation, global grad-norm clipping, Adam with eps 1e-5, here PyTorch's fused Adam kernel);
`rl.update=sb3` runs SB3's own loop. `rl.precision=bf16`
autocasts the policy's forward pass of the update to bfloat16 (the losses stay fp32).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import explained_variance

from hybrid.core.prediction import KeyPositions
from hybrid.data.scene import Scene
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.policy import policy_kwargs
from hybrid.rl.pool import build_pool, scene_dt
from hybrid.rl.progress import PPOProgress
from hybrid.rl.subscene import ground_truth_key_positions

MetricsLogger = Callable[[dict[str, float], int], None]
CheckpointEvaluator = Callable[[ActorCriticPolicy], float]  # the current policy -> val minADE on a fixed subset
_HALF_LOG_2PI = 0.5 * float(np.log(2 * np.pi))
MODEL_FILE = "policy.zip"
CHECKPOINT_FILE = "checkpoint.zip"  # the model mid-training; a rerun in the same out_dir resumes from it


class HybridPPO(PPO):
    """SB3's PPO with the lean update of the module docstring (`update="lean"`) and optional bf16 autocast."""

    def __init__(self, *args: Any, update: str = "lean", precision: str = "fp32", **kwargs: Any) -> None:
        self.update, self.precision = update, precision  # before super(): saved with the model, restored on load
        super().__init__(*args, **kwargs)

    def train(self) -> None:
        if self.update == "sb3":
            super().train()
            return
        policy = self.policy
        if not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output:
            raise ValueError("the lean PPO update needs a Box action space with a diagonal Gaussian (no gSDE)")
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = float(self.clip_range(self._current_progress_remaining))  # type: ignore[operator]
        if self.clip_range_vf is not None:
            raise ValueError("the lean PPO update has no value-function clipping (SB3's clip_range_vf)")
        buffer = self.rollout_buffer

        def flat(array: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(RolloutBuffer.swap_and_flatten(array), device=self.device)

        observations = {key: flat(value) for key, value in buffer.observations.items()}  # type: ignore[union-attr]
        actions = flat(buffer.actions)
        old_log_prob, advantages, returns = (
            flat(a).flatten() for a in (buffer.log_probs, buffer.advantages, buffer.returns)
        )
        size = len(actions)
        parameters = [p for p in policy.parameters() if p.requires_grad]
        statistics = []  # per minibatch: policy loss, value loss, entropy loss, clip fraction, approx KL
        loss = torch.zeros(())
        for _ in range(self.n_epochs):
            order = torch.as_tensor(np.random.permutation(size), device=self.device)  # SB3's draw, epoch by epoch
            stop = False
            for start in range(0, size, self.batch_size):
                index = order[start : start + self.batch_size]
                values, log_prob, entropy = self._evaluate(
                    {k: v[index] for k, v in observations.items()}, actions[index]
                )
                advantage = advantages[index]
                if self.normalize_advantage and len(advantage) > 1:
                    advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
                log_ratio = log_prob - old_log_prob[index]
                ratio = torch.exp(log_ratio)
                policy_loss = -torch.min(
                    advantage * ratio, advantage * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                ).mean()
                value_loss = F.mse_loss(returns[index], values)
                entropy_loss = -torch.mean(entropy)
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                with torch.no_grad():
                    approx_kl = torch.mean((ratio - 1) - log_ratio)
                    clipped = torch.mean((torch.abs(ratio - 1) > clip_range).float())
                    statistics.append(torch.stack([policy_loss, value_loss, entropy_loss, clipped, approx_kl]))
                if self.target_kl is not None and approx_kl.item() > 1.5 * self.target_kl:
                    stop = True
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if stop:
                break
        means = torch.stack(statistics).mean(dim=0).tolist()
        for name, value in zip(
            ("policy_gradient_loss", "value_loss", "entropy_loss", "clip_fraction", "approx_kl"), means, strict=True
        ):
            self.logger.record(f"train/{name}", value)
        self.logger.record("train/loss", loss.item())
        self.logger.record(
            "train/explained_variance", explained_variance(buffer.values.flatten(), buffer.returns.flatten())
        )
        self.logger.record("train/std", torch.exp(policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)

    def _evaluate(
        self, observations: dict[str, torch.Tensor], actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Values [B], log-likelihoods [B] and entropies [B] of `actions`: SB3's evaluate_actions in closed form."""
        policy = self.policy
        with torch.autocast(self.device.type, torch.bfloat16, enabled=self.precision == "bf16"):
            latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(observations))
            mean = policy.action_net(latent_pi)
            values = policy.value_net(latent_vf)
        mean, values = mean.float(), values.float().flatten()
        log_std = policy.log_std
        std = torch.ones_like(mean) * log_std.exp()
        log_prob = (-((actions - mean) ** 2) / (2 * std**2) - std.log() - _HALF_LOG_2PI).sum(dim=1)
        entropy = (0.5 + _HALF_LOG_2PI + std.log()).sum(dim=1)
        return values, log_prob, entropy


class CheckpointEvalCallback(BaseCallback):
    """Every `every` agent-steps, at the end of a rollout, logs `checkpoint_val_minADE` of the current policy
    (deterministic, on a fixed val subset) with step = the agent-steps trained so far."""

    def __init__(self, evaluate: CheckpointEvaluator, every: int, log_metrics: MetricsLogger | None) -> None:
        super().__init__()
        self.evaluate, self.every, self.log_metrics = evaluate, every, log_metrics
        self.next_at = every

    def _on_training_start(self) -> None:
        self.next_at = (self.num_timesteps // self.every + 1) * self.every  # a resumed run keeps the grid

    def _on_rollout_start(self) -> None:  # the previous rollout's update has run: num_timesteps are trained
        if self.num_timesteps >= self.next_at:
            self._log()

    def _on_training_end(self) -> None:
        if self.num_timesteps >= self.next_at:
            self._log()

    def _log(self) -> None:
        started = time.perf_counter()
        was_training = self.model.policy.training
        self.model.policy.set_training_mode(False)
        min_ade = self.evaluate(self.model.policy)
        self.model.policy.set_training_mode(was_training)
        seconds = time.perf_counter() - started
        if self.log_metrics is not None:
            self.log_metrics({"checkpoint_val_minADE": min_ade, "checkpoint_eval_seconds": seconds}, self.num_timesteps)
        self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True


class MetricsCallback(BaseCallback):
    """Logs one batch of metrics per rollout: episode reward and its parts (`rl/episode_<term>` for each of
    `reward_names`), PPO losses, entropy, throughput."""

    def __init__(self, log_metrics: MetricsLogger | None, reward_names: tuple[str, ...]) -> None:
        super().__init__()
        self.log_metrics = log_metrics
        self.reward_names = reward_names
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
            for term in self.reward_names:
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


def make_model(env: SubSceneVecEnv, policy_cfg: PolicyConfig, rl_cfg: RLConfig, seed: int) -> HybridPPO:
    kwargs = policy_kwargs(policy_cfg)
    if rl_cfg.update == "lean":  # one fused Adam kernel over all ~90 parameter tensors instead of a loop over them
        kwargs["optimizer_kwargs"] = {"eps": 1e-5, "fused": True}  # SB3's PPO default eps, kept
    return HybridPPO(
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
        policy_kwargs=kwargs,
        seed=seed,
        device=rl_cfg.device,
        verbose=0,
        update=rl_cfg.update,
        precision=rl_cfg.precision,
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
    label: str = "PPO",
    evaluate_checkpoint: CheckpointEvaluator | None = None,
    tracker_cfg: TrackerConfig | None = None,
) -> Path:
    """Train PPO on sub-scenes of `rl.train_fraction` of `scenes`; returns the saved model zip.

    `key_positions=None` builds the episodes from the ground-truth key positions (the paper's setting).
    Every `checkpoint_every` rollouts the model is saved to `out_dir/checkpoint.zip`; a call that
    finds one resumes from it (the environment's random stream restarts, so a resumed run is not
    bit-identical to an uninterrupted one). With `evaluate_checkpoint`, every `rl.checkpoint_eval_every`
    agent-steps the current policy is evaluated and `checkpoint_val_minADE` logged through `log_metrics`.
    The progress bar is named `label`. `tracker_cfg` is the tracker of
    `policy.action=residual`.
    """
    if checkpoint_every < 1:
        raise ValueError(f"checkpoint_every = {checkpoint_every} must be at least 1 rollout")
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
        model = HybridPPO.load(checkpoint, env=env, device=rl_cfg.device)
        model.update, model.precision = rl_cfg.update, rl_cfg.precision
        remaining = max(rl_cfg.total_timesteps - model.num_timesteps, 0)
    else:
        model = make_model(env, policy_cfg, rl_cfg, seed)
        remaining = rl_cfg.total_timesteps
    callbacks: list[BaseCallback] = [
        MetricsCallback(log_metrics, tuple(reward_cfg.weights)),
        CheckpointCallback(checkpoint, checkpoint_every),
    ]
    if evaluate_checkpoint is not None and rl_cfg.checkpoint_eval_every > 0:
        callbacks.append(CheckpointEvalCallback(evaluate_checkpoint, rl_cfg.checkpoint_eval_every, log_metrics))
    if progress:  # the console's labelled bar (hybrid/rl/progress.py), not SB3's unlabelled one
        callbacks.append(PPOProgress(label, remaining))
    model.learn(remaining, callback=callbacks, reset_num_timesteps=not resumed)
    path = out_dir / MODEL_FILE
    save_atomically(model, path)
    checkpoint.unlink(missing_ok=True)
    return path
