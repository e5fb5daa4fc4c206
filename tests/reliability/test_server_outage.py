"""A real `mlflow server` that goes away in the middle of a DL training: the command rides out an outage
shorter than MLflow's retries, or stops with one message when the server stays away; either way a rerun of the
same command completes without retraining what was finished, and no row is lost or duplicated."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.cli import experiment_runs, start_train
from tests.reliability.mlflow_server import MlflowServer

OUTAGE_S = 60
RETRY_ONCE = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "1", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1"}
DL = [
    "profile=smoke",
    "stage=dl",
    "data.num_train=40",
    "data.num_val=6",
    "data.num_test=2",
    "data.num_workers=0",
    "trainer.max_epochs=5",
    "tracking.rerun_scenes=0",
]


@pytest.fixture
def server(tmp_path: Path):
    server = MlflowServer(tmp_path)
    server.start()
    yield server
    server.stop()


def wait_for_training(workspace: Path, process: subprocess.Popen, timeout: float = 300) -> None:
    """Until the first epoch's checkpoint exists and training has not finished."""
    deadline = time.monotonic() + timeout
    while not list((workspace / "stages" / "dl").glob("*/checkpoints/last.ckpt")):
        assert process.poll() is None, (workspace / "train.log").read_text()[-3000:]
        assert time.monotonic() < deadline, "DL training did not start"
        time.sleep(0.2)
    assert not list((workspace / "stages" / "dl").glob("*/best.ckpt")), "training ended before the outage"


def rerun_reuses_the_finished_row(workspace: Path, server: MlflowServer) -> None:
    rerun = start_train(workspace, server.uri, *DL)
    assert rerun.wait(timeout=300) == 0, (workspace / "train.log").read_text()[-3000:]
    assert "a finished run with the same config exists; skipping" in (workspace / "train.log").read_text()
    rows = [run for run in experiment_runs(server.uri, "hybrid") if "row" in run.data.tags]
    assert [run.info.status for run in rows].count("FINISHED") == 1, [(r.info.run_name, r.info.status) for r in rows]


def test_an_outage_shorter_than_the_retries_is_ridden_out(tmp_path: Path, server: MlflowServer):
    process = start_train(tmp_path, server.uri, *DL)
    wait_for_training(tmp_path, process)
    server.stop()
    time.sleep(OUTAGE_S)
    server.start()
    assert process.wait(timeout=600) == 0, (tmp_path / "train.log").read_text()[-3000:]

    runs = experiment_runs(server.uri, "hybrid")
    assert sorted(run.info.status for run in runs) == ["FINISHED", "FINISHED"]  # the row and its parent
    (row,) = [run for run in runs if "row" in run.data.tags]
    assert {"val_minFDE", "dl_train_seconds", "dl/val_minFDE"} <= set(row.data.metrics)
    rerun_reuses_the_finished_row(tmp_path, server)


def test_a_server_that_stays_away_stops_the_command_and_a_rerun_resumes(
    tmp_path: Path, server: MlflowServer, monkeypatch
):
    for name, value in RETRY_ONCE.items():  # so that the first command gives up within seconds
        monkeypatch.setenv(name, value)
    process = start_train(tmp_path, server.uri, *DL)
    wait_for_training(tmp_path, process)
    server.stop()
    assert process.wait(timeout=300) == 4, (tmp_path / "train.log").read_text()[-3000:]
    log = (tmp_path / "train.log").read_text()
    assert log.count("hybrid.train: error:") == 1 and "stopped answering" in log and "Traceback" not in log, log[-3000:]

    server.start()
    for name in RETRY_ONCE:
        monkeypatch.delenv(name)
    rerun = start_train(tmp_path, server.uri, *DL)
    assert rerun.wait(timeout=600) == 0, (tmp_path / "train.log").read_text()[-3000:]
    runs = experiment_runs(server.uri, "hybrid")
    rows = {run.info.status: run for run in runs if "row" in run.data.tags}
    assert sorted(rows) == ["FINISHED", "KILLED"]  # the first attempt, marked by the rerun, and the rerun
    parents = sorted(run.info.status for run in runs if "row" not in run.data.tags)
    assert parents == ["FINISHED", "KILLED"]
    # the rerun resumed from the interrupted training's last checkpoint instead of starting over
    client = MlflowClient(server.uri)
    epochs = client.get_metric_history(rows["FINISHED"].info.run_id, "dl/val_minFDE")
    assert 0 < len(epochs) < 5, [m.step for m in epochs]
