"""A checkpoint evaluation along PPO training only reads the policy: the training it interrupts ends at the same
weights, bit for bit, as one without evaluations (Table 3's checkpoints are scored without moving the policies)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from hybrid.config import Config
from hybrid.data.config import DataConfig
from hybrid.data.sources import load_splits
from hybrid.eval.evaluate import evaluate
from hybrid.rl.ppo import HybridPPO, train_policy
from hybrid.rl.rollout import RLPredictor
from hybrid.rl.subscene import ground_truth_key_positions


def test_checkpoint_evaluations_leave_the_trained_weights_unchanged(tmp_path: Path):
    data = load_splits(
        DataConfig(num_train=20, num_val=4, num_test=1, num_workers=0, cache_dir=str(tmp_path / "data")), progress=False
    )
    cfg = Config()
    rl = dataclasses.replace(
        cfg.rl, total_timesteps=2048, n_steps=8, num_envs=32, batch_size=128, n_epochs=2, train_fraction=1.0
    )
    val = data.splits["val"]
    keys = ground_truth_key_positions(val, rl.key_steps)
    scores: list[float] = []

    def evaluate_policy(policy) -> float:
        predictor = RLPredictor(None, cfg.policy, cfg.env, cfg.reward, rl, policy=policy, tracker_cfg=cfg.tracker)
        scores.append(evaluate(predictor.predict(val, keys), val, cfg.eval)["minADE"])
        return scores[-1]

    def trained_weights(every: int, name: str) -> torch.Tensor:
        path = train_policy(
            data.splits["train"],
            None,
            cfg.policy,
            cfg.env,
            cfg.reward,
            dataclasses.replace(rl, checkpoint_eval_every=every),
            seed=0,
            out_dir=tmp_path / name,
            progress=False,
            evaluate_checkpoint=evaluate_policy,
            tracker_cfg=cfg.tracker,
        )
        return torch.cat([p.detach().flatten() for p in HybridPPO.load(path).policy.parameters()])

    without = trained_weights(0, "without")
    assert not scores
    evaluated = trained_weights(512, "evaluated")
    assert len(scores) >= 3  # the evaluations ran, mid-training
    assert torch.equal(evaluated, without)
