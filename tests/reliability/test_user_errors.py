"""Expected errors, end to end: one message on stderr, no traceback, the error's own exit code, and the runs
marked FAILED with the reason; unexpected errors keep their traceback."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from hybrid.config import to_config
from hybrid.core.errors import UserError, exit_on_user_error
from hybrid.eval.baselines import ConstantVelocityPredictor
from hybrid.stages import NonFiniteResult, run_stage
from hybrid.tracking.runs import ERROR_TAG, Tracker
from tests.cli import REPO, TINY, experiment_runs, run_train, train_env

AV1_SAMPLE = "av1/forecasting_sample"


def assert_one_message(result: subprocess.CompletedProcess, code: int, *words: str, marker: str = ": error:") -> None:
    output = result.stdout + result.stderr
    assert result.returncode == code, output[-3000:]
    assert "Traceback" not in output and "Error executing job" not in output, output[-3000:]
    assert result.stderr.count(marker) == 1, result.stderr[-3000:]
    for word in words:
        assert word in result.stderr, (word, result.stderr[-3000:])


@pytest.fixture
def bad_av1_root(tmp_path: Path, shared_data: Path) -> tuple[Path, Path]:
    """The AV1 sample with one X coordinate replaced by text."""
    root = tmp_path / "av1"
    shutil.copytree(shared_data / AV1_SAMPLE, root, ignore=shutil.ignore_patterns("*.txt"))
    bad = sorted(root.glob("*.csv"))[0]
    lines = bad.read_text().splitlines()
    header, row = lines[0].split(","), lines[4].split(",")
    row[header.index("X")] = "north"
    lines[4] = ",".join(row)
    bad.write_text("\n".join(lines) + "\n")
    return root, bad


@pytest.mark.parametrize("multirun", [False, True], ids=["run", "sweep"])
def test_bad_data_file_is_one_message_naming_the_file(tmp_path, sqlite_uri, bad_av1_root, multirun):
    root, bad = bad_av1_root
    seeds = ["seed=0,1"] if multirun else []
    result = run_train(
        tmp_path, sqlite_uri, "profile=smoke", "stage=baseline", "data=av1", f"data.root={root}", *seeds,
        multirun=multirun,
    )  # fmt: skip
    assert_one_message(result, 3, str(bad), "column 'X'", "data.skip_invalid=true")
    (parent,) = experiment_runs(sqlite_uri, "hybrid")  # the job failed before any row started
    assert parent.info.status == "FAILED"
    assert str(bad) in parent.data.tags[ERROR_TAG]


@pytest.mark.parametrize("multirun", [False, True], ids=["run", "sweep"])
@pytest.mark.parametrize(
    ("override", "code", "marker", "words"),
    [
        ("seed=-3", 2, ": error:", ("config key 'seed'", "-3")),
        ("stage.nope=1", 1, "Could not override 'stage.nope'", ("Key 'nope' not in 'StageConfig'",)),  # Hydra's
    ],
    ids=["bad_value", "bad_key"],
)
def test_bad_config_is_one_message_naming_the_key(tmp_path, sqlite_uri, override, code, marker, words, multirun):
    result = run_train(tmp_path, sqlite_uri, *TINY, "stage=baseline", override, multirun=multirun)
    assert_one_message(result, code, *words, marker=marker)
    assert not (tmp_path / "data").exists() and not (tmp_path / "stages").exists()  # no work started


def test_the_traceback_is_shown_when_asked_for(tmp_path, sqlite_uri):
    command = [sys.executable, "-m", "hybrid.train", *TINY, "seed=-3"]
    env = {**train_env(sqlite_uri), "HYDRA_FULL_ERROR": "1"}
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "Traceback" in result.stderr and "ConfigError" in result.stderr


def test_empty_val_split_names_the_key(tmp_path, sqlite_uri, shared_data):
    root = tmp_path / "av1"
    shutil.copytree(shared_data / AV1_SAMPLE, root / "train", ignore=shutil.ignore_patterns("*.txt"))
    result = run_train(tmp_path, sqlite_uri, "profile=smoke", "stage=baseline", "data=av1", f"data.root={root}")
    assert_one_message(result, 2, "data.num_val", "val split", str(root))


def test_sweep_parent_ends_finished_after_a_clean_sweep(tmp_path, sqlite_uri):
    result = run_train(tmp_path, sqlite_uri, *TINY, "stage=baseline", "seed=0,1", multirun=True)
    assert result.returncode == 0, result.stderr[-3000:]
    runs = experiment_runs(sqlite_uri, "hybrid")
    (parent,) = [run for run in runs if run.data.tags.get("sweep") == "true"]
    assert parent.info.status == "FINISHED" and ERROR_TAG not in parent.data.tags
    children = [run for run in runs if "row" in run.data.tags]
    assert len(children) == 4 and {run.info.status for run in children} == {"FINISHED"}


def test_non_finite_metrics_fail_the_row_and_the_parent(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MLflow's default artifact root is ./mlruns
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        cfg = compose("config", overrides=[*TINY, "stage=baseline", f"data.cache_dir={tmp_path / 'data'}"])
    predict = ConstantVelocityPredictor.predict

    def diverged(self, scenes):
        prediction = predict(self, scenes)
        prediction.trajectories[:] = np.nan
        return prediction

    monkeypatch.setattr(ConstantVelocityPredictor, "predict", diverged)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = Tracker(uri, "hybrid", None, "job", {})
    with pytest.raises(NonFiniteResult, match="row cv: the predictor produced non-finite positions") as failure:
        run_stage(to_config(cfg), "", tracker)
    tracker.fail(failure.value)

    runs = {run.info.run_name: run for run in experiment_runs(uri, "hybrid")}
    assert runs["cv/seed0"].info.status == "FAILED" and not runs["cv/seed0"].data.metrics
    assert runs["job"].info.status == "FAILED" and "NonFiniteResult" in runs["job"].data.tags[ERROR_TAG]
    assert "lane_follow/seed0" not in runs  # the job stops at the failed row


def test_user_errors_exit_with_their_code_and_others_keep_their_traceback(capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)

    @exit_on_user_error("cmd")
    def fails(error: Exception) -> None:
        raise error

    with pytest.raises(SystemExit) as exited:
        fails(NonFiniteResult("row x: non-finite metrics ['val_minADE']; nothing was logged"))
    assert exited.value.code == 5
    err = capsys.readouterr().err
    assert err.startswith("cmd: error: row x") and NonFiniteResult.hint in err and "Traceback" not in err
    with pytest.raises(RuntimeError, match="a bug"):
        fails(RuntimeError("a bug"))
    assert UserError.exit_code == 1


@pytest.mark.parametrize(
    ("args", "code", "words"),
    [
        (["--metrics", "no_such_table"], 2, ("unknown table 'no_such_table'", "rl_table")),
        (["--metrics", "rl_table", "--profile", "default"], 6, ("no finished runs for table 'rl_table'",)),
    ],
    ids=["unknown_table", "no_finished_runs"],
)
def test_report_metrics_errors(tmp_path, sqlite_uri, args, code, words):
    command = [sys.executable, "-m", "hybrid.report", *args, "--metrics-out", str(tmp_path / "m.json")]
    result = subprocess.run(
        command, cwd=tmp_path, env=train_env(sqlite_uri), capture_output=True, text=True, timeout=120
    )
    assert_one_message(result, code, *words)
    assert not (tmp_path / "m.json").exists()
    assert MlflowClient(sqlite_uri).search_experiments()  # the store stays readable
