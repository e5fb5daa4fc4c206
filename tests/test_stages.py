"""Helpers of `hybrid.stages` that every row's metrics go through."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hybrid.config import Config
from hybrid.stages import RL_TRAINING_LOG, StageRunner, mode_entropy


def test_mode_entropy_is_log_k_for_uniform_modes_and_zero_for_a_sure_one():
    uniform = np.full((4, 6), 1 / 6, np.float32)
    sure = np.eye(6, dtype=np.float32)[[0, 3]]
    assert math.isclose(mode_entropy(uniform), math.log(6), rel_tol=1e-6)
    assert mode_entropy(sure) < 1e-9
    assert math.isclose(mode_entropy(np.concatenate([uniform[:2], sure])), math.log(6) / 2, rel_tol=1e-6)


class RecordingRun:
    """What `_ensure_rl_policy` logs to a run: metrics with their steps, and tags."""

    def __init__(self) -> None:
        self.metrics: list[tuple[dict[str, float], int]] = []
        self.tags: dict[str, str] = {}

    def log_metrics(self, metrics: dict[str, float], step: int = 0) -> None:
        self.metrics.append((dict(metrics), step))

    def set_tags(self, tags: dict[str, str]) -> None:
        self.tags.update(tags)


def test_a_reused_policy_replays_its_training_curves_and_a_policy_without_them_is_trained_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from hybrid.rl import ppo

    trainings = []

    def train_policy(*args, out_dir: Path, log_metrics, **kwargs) -> Path:
        trainings.append(out_dir)
        log_metrics({"rollout_reward": -1.0 * len(trainings)}, 256)
        log_metrics({"checkpoint_val_minADE": 2.5}, 512)
        (out_dir / "policy.zip").write_bytes(b"policy")
        return out_dir / "policy.zip"

    monkeypatch.setattr(ppo, "train_policy", train_policy)
    runner = object.__new__(StageRunner)  # the method reads only cfg, data, val and the checkpoint evaluator
    runner.cfg, runner.val = Config(), []
    runner.data = SimpleNamespace(splits={"train": []})
    runner._checkpoint_evaluator = lambda: None
    model = tmp_path / "rl" / "policy.zip"
    model.parent.mkdir(parents=True)

    trained = RecordingRun()
    runner._ensure_rl_policy(model, trained, "rl")
    assert len(trainings) == 1 and trained.tags == {"rl_stage": "trained"}
    assert trained.metrics[:2] == [({"rollout_reward": -1.0}, 256), ({"checkpoint_val_minADE": 2.5}, 512)]
    assert "rl_train_seconds" in trained.metrics[-1][0]

    reused = RecordingRun()
    runner._ensure_rl_policy(model, reused, "rl")
    assert len(trainings) == 1 and reused.tags == {"rl_stage": "reused"}
    # the same curves at the same steps; no training time, as none was spent
    assert reused.metrics[:2] == trained.metrics[:2]
    assert all("rl_train_seconds" not in metrics for metrics, _ in reused.metrics)

    (tmp_path / "rl" / RL_TRAINING_LOG).unlink()  # an output from before training logs were kept
    again = RecordingRun()
    runner._ensure_rl_policy(model, again, "rl")
    assert len(trainings) == 2 and again.tags == {"rl_stage": "trained"}
    assert again.metrics[0] == ({"rollout_reward": -2.0}, 256)
