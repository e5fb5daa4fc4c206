"""Parallel jobs (joblib launcher) record every run under the sweep's parent, in the sweep's experiment,
once, with every metric, against a sqlite store and against a real `mlflow server`; an unreachable server
stops the CLI before any work starts."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.cli import TINY, TINY_RL, child_runs, experiment_runs, run_train
from tests.reliability.mlflow_server import MlflowServer, free_port

ROWS, SEEDS = ("vanilla", "vanilla_kin"), (0,)
SWEEP = [
    "ablation=rl_table",
    f"row={','.join(ROWS)}",
    f"seed={','.join(map(str, SEEDS))}",
    "hydra/launcher=joblib",
    "hydra.launcher.n_jobs=2",
    *TINY,
    *TINY_RL,
    "rl.total_timesteps=128",  # two rollouts: two points in every training metric's history
]
RL_METRICS = {"val_minADE", "val_minFDE", "val_MR", "val_goal_reach_rate", "val_untrained_minADE", "rl_train_seconds"}
HISTORY = ("rl/value_loss", "rl/agent_steps_per_s")


@pytest.fixture
def mlflow_server(tmp_path: Path) -> Iterator[str]:
    """A real tracking server on a free local port, killed at the end."""
    server = MlflowServer(tmp_path)
    server.start()
    try:
        yield server.uri
    finally:
        server.stop()


@pytest.fixture(params=["sqlite", "server"])
def store(request) -> str:
    return request.getfixturevalue("mlflow_server" if request.param == "server" else "sqlite_uri")


def test_parallel_jobs_lose_and_duplicate_nothing(tmp_path: Path, store: str):
    result = run_train(tmp_path, store, *SWEEP, multirun=True, timeout=400)
    assert result.returncode == 0, result.stderr[-4000:]
    assert "Joblib.Parallel(n_jobs=2" in result.stdout

    runs = experiment_runs(store, "rl_table")
    parents = [run for run in runs if run.data.tags.get("sweep") == "true"]
    assert len(parents) == 1
    children = child_runs(runs)
    assert {run.data.tags["mlflow.parentRunId"] for run in children} == {parents[0].info.run_id}
    assert len({run.data.tags["pid"] for run in children}) == 2  # two worker processes did the work
    assert not experiment_runs(store, "Default")

    # one run per (row, seed), the spline and tracker references included: the parallel job that reaches one second
    # waits on the row's lock, then finds the first one's run
    runs_per_row = Counter((run.data.tags["row"], run.data.tags["seed"]) for run in children)
    assert runs_per_row == {(row, str(seed)): 1 for row in (*ROWS, "spline", "tracker") for seed in SEEDS}, runs_per_row
    assert {run.info.status for run in children} == {"FINISHED"}

    client = MlflowClient(store)
    for run in children:
        if run.data.tags["row"] in ("spline", "tracker"):
            assert {"val_minADE", "val_goal_reach_rate"} <= set(run.data.metrics)
            continue
        assert set(run.data.metrics) >= RL_METRICS, RL_METRICS - set(run.data.metrics)
        for name in HISTORY:
            assert [m.step for m in client.get_metric_history(run.info.run_id, name)] == [64, 128], name
    print(
        f"\n{len(children)} child runs from {len(SEEDS) * len(ROWS)} jobs on 2 workers ({store.split(':')[0]}): "
        "0 lost, 0 duplicated, 0 in Default"
    )


@pytest.mark.parametrize("multirun", [False, True], ids=["run", "multirun"])
def test_unreachable_server_stops_the_cli_before_any_work(tmp_path: Path, multirun: bool):
    started = time.monotonic()
    result = run_train(tmp_path, f"http://127.0.0.1:{free_port()}", "stage=baseline", *TINY, multirun=multirun)
    elapsed = time.monotonic() - started
    assert result.returncode == 4, result.stderr[-2000:]
    assert "unreachable" in result.stderr and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert result.stderr.count("hybrid.train: error:") == 1, result.stderr[-2000:]
    assert not (tmp_path / "data").exists() and not (tmp_path / "stages").exists()
    assert elapsed < 60, f"took {elapsed:.0f} s to notice"
