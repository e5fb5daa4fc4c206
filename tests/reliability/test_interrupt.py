"""Interrupted work loses nothing: a SIGKILLed sweep is marked, skipped where done, and completed by a rerun;
PPO training resumes from its last checkpoint."""

from __future__ import annotations

import csv
import time
from collections import Counter
from pathlib import Path

import pytest
from lightning.pytorch.loggers import CSVLogger
from stable_baselines3 import PPO

from hybrid.data.config import DataConfig, SyntheticConfig
from hybrid.data.sources import load_splits
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.train import fit
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig
from hybrid.rl.ppo import CHECKPOINT_FILE, MODEL_FILE, train_policy
from tests.cli import TINY, child_runs, experiment_runs, kill_group, run_train, start_train
from tests.rl.scenes import road_scene

SEEDS = (0, 1, 2, 3)
SWEEP = ["stage=baseline", f"seed={','.join(map(str, SEEDS))}", *TINY, "data.num_val=20"]


def _wait_for(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def test_killed_sweep_is_marked_and_a_rerun_completes_only_the_missing_rows(tmp_path: Path, sqlite_uri: str):
    sweep = start_train(tmp_path, sqlite_uri, *SWEEP, multirun=True)
    try:

        def finished_and_running():
            children = child_runs(experiment_runs(sqlite_uri, "hybrid"))
            statuses = Counter(run.info.status for run in children)
            return children if statuses["FINISHED"] >= 1 and statuses["RUNNING"] >= 1 else None

        _wait_for(finished_and_running, 240, "a finished child run while the next one runs")
    finally:
        kill_group(sweep)
    before = {run.info.run_id: run for run in child_runs(experiment_runs(sqlite_uri, "hybrid"))}
    finished_before = {rid for rid, run in before.items() if run.info.status == "FINISHED"}
    killed = {rid for rid, run in before.items() if run.info.status == "RUNNING"}
    assert finished_before and killed
    assert len(finished_before) < 2 * len(SEEDS), "the sweep finished before it could be killed"

    rerun = run_train(tmp_path, sqlite_uri, *SWEEP, multirun=True)
    assert rerun.returncode == 0, rerun.stderr[-4000:]
    assert "marked" in rerun.stdout and "KILLED" in rerun.stdout

    after = {run.info.run_id: run for run in child_runs(experiment_runs(sqlite_uri, "hybrid"))}
    assert all(after[rid].info.status == "KILLED" for rid in killed)
    assert all(after[rid].info.status == "FINISHED" for rid in finished_before)
    assert not [run for run in experiment_runs(sqlite_uri, "hybrid") if run.info.status == "RUNNING"]
    finished = Counter(
        (run.data.tags["row"], run.data.tags["seed"]) for run in after.values() if run.info.status == "FINISHED"
    )
    expected = {(row, str(seed)) for row in ("cv", "lane_follow") for seed in SEEDS}
    assert set(finished) == expected and set(finished.values()) == {1}, finished  # each once, none lost
    rerun_created = set(after) - set(before)
    assert len(rerun_created) == len(expected) - len(finished_before)  # the finished rows were skipped
    print(
        f"\nkilled {len(killed)} running child run(s) after {len(finished_before)} finished; rerun added "
        f"{len(rerun_created)}, {len(expected)} (row, seed) finished exactly once"
    )


ROLLOUT = 8 * 8  # n_steps * num_envs
RESUMABLE = RLConfig(total_timesteps=6 * ROLLOUT, n_steps=8, num_envs=8, batch_size=32, n_epochs=1, train_fraction=1.0)


class Interrupted(Exception):
    """Stands in for a SIGKILL in the middle of training."""


def test_ppo_resumes_from_its_last_checkpoint(tmp_path: Path):
    scenes, policy = [road_scene()], PolicyConfig(name="mlp")

    def die_at_rollout_four(metrics: dict[str, float], step: int) -> None:
        if step >= 3 * ROLLOUT:
            raise Interrupted

    with pytest.raises(Interrupted):
        train_policy(
            scenes, None, policy, EnvConfig(), RewardConfig(), RESUMABLE, 0, tmp_path, die_at_rollout_four,
            progress=False, checkpoint_every=1,
        )  # fmt: skip
    checkpoint = tmp_path / CHECKPOINT_FILE
    assert checkpoint.exists() and not (tmp_path / MODEL_FILE).exists()
    saved_steps = PPO.load(checkpoint, device="cpu").num_timesteps
    assert saved_steps >= 2 * ROLLOUT

    logged: list[int] = []
    path = train_policy(
        scenes, None, policy, EnvConfig(), RewardConfig(), RESUMABLE, 0, tmp_path,
        lambda metrics, step: logged.append(step), progress=False, checkpoint_every=1,
    )  # fmt: skip
    assert logged[0] == saved_steps + ROLLOUT  # went on from the checkpoint, not from step 0
    assert PPO.load(path, device="cpu").num_timesteps == RESUMABLE.total_timesteps
    assert not checkpoint.exists()  # finished: nothing left to resume


class DiesInSecondEpoch(CSVLogger):
    """A logger that stands in for a SIGKILL as soon as the second epoch logs anything."""

    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        if metrics.get("epoch", 0) >= 1:
            raise Interrupted
        super().log_metrics(metrics, step)


def test_dl_training_resumes_from_its_last_checkpoint(tmp_path: Path):
    synthetic = SyntheticConfig(max_agents=8)
    data = load_splits(
        DataConfig(num_train=8, num_val=2, num_test=0, num_workers=0, cache_dir=str(tmp_path), synthetic=synthetic),
        progress=False,
    )
    trainer = TrainerConfig(max_epochs=2, batch_size=4, log_every_n_steps=1)
    train, val, out_dir = data.splits["train"], data.splits["val"], tmp_path / "dl"

    with pytest.raises(Interrupted):
        fit(train, val, ModelConfig(), trainer, 0, out_dir, DiesInSecondEpoch(tmp_path, "killed"), 0, False)
    assert (out_dir / "checkpoints" / "last.ckpt").exists()

    resumed = CSVLogger(tmp_path, "resumed")
    best = fit(train, val, ModelConfig(), trainer, 0, out_dir, resumed, 0, False)
    with open(Path(resumed.log_dir) / "metrics.csv") as file:
        epochs = {row["epoch"] for row in csv.DictReader(file) if row.get("epoch")}
    assert epochs == {"1"}  # only the epoch the killed run did not finish was trained again
    assert best.exists()
