"""PPO's labelled progress bar: the console's one bar style (hybrid/core/console.py) instead of SB3's
unlabelled rich bar, so a sweep's console says which policy is training."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from hybrid.core.console import progress


class PPOProgress(BaseCallback):
    """Counts the agent-steps of one `learn` call; the postfix says whether PPO is collecting a rollout
    or updating on it (an update prints no steps, so without it the bar would look stuck)."""

    def __init__(self, label: str, total: int) -> None:
        super().__init__()
        self.label = label
        self.total = total
        self.bar = None
        self.first_step = 0

    def _on_training_start(self) -> None:
        self.first_step = self.num_timesteps  # a resumed model counts on from its checkpoint
        self.bar = progress(desc=self.label, total=self.total, unit="agent-step")

    def _on_rollout_start(self) -> None:
        self.bar.set_postfix_str("rollout", refresh=False)

    def _on_step(self) -> bool:
        self.bar.update(min(self.num_timesteps - self.first_step, self.total) - self.bar.n)
        return True

    def _on_rollout_end(self) -> None:
        self.bar.set_postfix_str("update")

    def _on_training_end(self) -> None:
        self.bar.set_postfix_str("done", refresh=False)
        self.bar.close()
