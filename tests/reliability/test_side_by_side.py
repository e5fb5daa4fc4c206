"""Project commands (two trainings, the data preparation, a prediction) started at the same moment in one fresh
working directory, with no sweep launcher to
create the store first: every command finishes, the store, the experiment and the data cache are each built
once, and every row lands once, FINISHED. Repeated, because a race shows up only some of the time."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.cli import TINY, train_env

# HYBRID_SIDE_BY_SIDE_REPEATS=10 for the full check; CI runs fewer to stay within its budget
REPEATS = int(os.environ.get("HYBRID_SIDE_BY_SIDE_REPEATS", "2"))
DATA = [override for override in TINY if override.startswith(("profile=", "data."))]


def commands(av1_sample: Path) -> list[list[str]]:
    """Two trainings on different seeds and the data preparation, all on the same data config, and a prediction."""
    train = [sys.executable, "-m", "hybrid.train", *TINY, "stage=baseline"]
    predict = [
        sys.executable, "-m", "hybrid.predict", "row=cv", "data=av1", f"data.root={av1_sample}",
        "predict.output=cv.h5", "model.num_modes=6",
    ]  # fmt: skip
    return [[*train, "seed=1"], [*train, "seed=2"], [sys.executable, "-m", "hybrid.data.prepare", *DATA], predict]


@pytest.mark.parametrize("attempt", range(REPEATS))
def test_commands_side_by_side_on_a_fresh_directory(tmp_path: Path, shared_data: Path, attempt: int):
    env = train_env("sqlite:///mlflow.db")  # the default store, created by whichever command gets there first
    env.pop("MLFLOW_TRACKING_URI")
    processes = [
        subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for command in commands(shared_data / "av1" / "forecasting_sample")
    ]
    outputs = [process.communicate(timeout=600)[0] for process in processes]
    for process, output in zip(processes, outputs, strict=True):
        assert process.returncode == 0, output[-4000:]

    # one synthetic cache shared by the first three commands, built once (the prediction reads its files directly)
    built = sum(output.count("] - cached {") for output in outputs[:3])
    assert built == 1, "the data cache was built more than once:\n" + "\n".join(o[-1500:] for o in outputs)
    assert len(list((tmp_path / ".cache" / "data").glob("*/manifest.json"))) == 1

    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    experiments = [e.name for e in client.search_experiments()]
    assert (tmp_path / "cv.h5").is_file()
    assert len(experiments) == len(set(experiments)), experiments
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()], max_results=100)
    assert {run.info.status for run in runs} == {"FINISHED"}
    tags = [run.data.tags for run in runs]
    rows = sorted((tag["seed"], tag["row"]) for tag in tags if "row" in tag and tag.get("stage") == "baseline")
    assert rows == [("1", "cv"), ("1", "lane_follow"), ("2", "cv"), ("2", "lane_follow")]
    assert [tag.get("predicted_row") for tag in tags if "row" in tag and tag.get("stage") == "predict"] == ["cv"]
