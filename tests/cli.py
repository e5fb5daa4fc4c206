"""`python -m hybrid.train` as a user types it, run in a scratch workspace, and its MLflow store read back.

Shared by the CLI tests (tests/test_train_cli.py) and the reliability suite (tests/reliability/); `run_in_process`
is one such job in the test's own process, for tests that look inside it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from hybrid import ensemble_rows, imitation_rows
from hybrid.config import register_configs, to_config
from hybrid.stages import Results, run_stage
from hybrid.tracking.callbacks import PARENT_RUN_ENV
from hybrid.tracking.runs import Tracker

REPO = Path(__file__).resolve().parents[1]
# the smallest runs that still go through every step of a stage
TINY = [
    "profile=smoke",
    "data.num_train=20",
    "data.num_val=3",
    "data.num_test=1",
    "data.num_workers=0",
    "data.synthetic.max_agents=8",
    "tracking.rerun_scenes=0",
]
TINY_RL = [
    "rl.total_timesteps=64",
    "rl.n_steps=8",
    "rl.num_envs=8",
    "rl.batch_size=32",
    "rl.n_epochs=1",
]


def train_command(workspace: Path, *overrides: str, multirun: bool = False) -> list[str]:
    """The CLI as a user types it, with every output (store, caches, stage outputs, Hydra dirs) in `workspace`."""
    return [
        sys.executable,
        "-m",
        "hybrid.train",
        *(["--multirun"] if multirun else []),
        f"hydra.run.dir={workspace / 'outputs'}",
        f"hydra.sweep.dir={workspace / 'multirun'}",
        f"data.cache_dir={workspace / 'data'}",
        f"work_dir={workspace / 'stages'}",
        *overrides,
    ]


def train_env(tracking_uri: str) -> dict[str, str]:
    env = {**os.environ, "MLFLOW_TRACKING_URI": tracking_uri, "PYTHONPATH": str(REPO)}
    env.pop(PARENT_RUN_ENV, None)
    env.pop("HYDRA_FULL_ERROR", None)  # user errors as users see them: one message, no traceback
    return env


def run_train(
    workspace: Path, tracking_uri: str, *overrides: str, multirun: bool = False, timeout: float = 300
) -> subprocess.CompletedProcess:
    """Run the CLI to completion in `workspace`; the caller checks the return code."""
    return subprocess.run(
        train_command(workspace, *overrides, multirun=multirun),
        cwd=workspace,
        env=train_env(tracking_uri),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start_train(workspace: Path, tracking_uri: str, *overrides: str, multirun: bool = False) -> subprocess.Popen:
    """Start the CLI in its own process group (so a test can kill the whole sweep at once)."""
    log = (workspace / "train.log").open("ab")
    return subprocess.Popen(
        train_command(workspace, *overrides, multirun=multirun),
        cwd=workspace,
        env=train_env(tracking_uri),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def kill_group(process: subprocess.Popen) -> None:
    """SIGKILL the process group of `process` (its session, started by `start_train` or a server)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)


def experiment_runs(tracking_uri: str, experiment: str) -> list:
    """Every run of `experiment` (parents and children), any status."""
    client = MlflowClient(tracking_uri)
    found = client.get_experiment_by_name(experiment)
    if found is None:
        return []
    return client.search_runs([found.experiment_id], max_results=5000)


def child_runs(runs: list) -> list:
    return [run for run in runs if "row" in run.data.tags]


def run_in_process(workspace: Path, store: str, *overrides: str) -> Results:
    """One job of `python -m hybrid.train`, in this process, with its own caches and stage outputs."""
    workspace.mkdir(parents=True)
    paths = [f"work_dir={workspace / 'stages'}", f"data.cache_dir={workspace / 'data'}"]
    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        cfg = compose("config", overrides=[*TINY, *paths, "tracking.skip_finished=false", *overrides])
    config = to_config(cfg)
    imitation_rows.register_rows()
    ensemble_rows.register_rows()
    tracker = Tracker(store, config.tracking.experiment, None, "in_process", {})
    try:
        return run_stage(config, OmegaConf.to_yaml(cfg), tracker)
    finally:
        tracker.close()
