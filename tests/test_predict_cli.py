"""`python -m hybrid.predict` as a user types it: leaderboard files of a test split, and the predict run in MLflow."""

from __future__ import annotations

import hashlib
import json
import shlex
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from hybrid.config import register_configs, to_config
from hybrid.predict import MissingTrainedStage, check_predict_config, run_predict
from hybrid.tracking.runs import Tracker
from tests.av1_files import write_test_obs
from tests.cli import REPO, TINY, experiment_runs, run_train, train_env

pytestmark = pytest.mark.slow
register_configs()


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("predict")


@pytest.fixture(scope="module")
def av1_root(shared_data: Path, workspace: Path) -> Path:
    """Released AV1 layout: train/ and val/ sequences, test_obs/ with observed-only files and one full file."""
    root = workspace / "av1"
    sample = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))
    for split, files in (("train", sample[:3]), ("val", sample[3:])):
        (root / split).mkdir(parents=True)
        for path in files:
            (root / split / path.name).symlink_to(path)
    for path in sample[:2]:
        write_test_obs(path, root / "test_obs" / path.name)
    (root / "test_obs" / sample[2].name).symlink_to(sample[2])
    return root


def _uri(workspace: Path) -> str:
    return f"sqlite:///{workspace / 'mlflow.db'}"


def _overrides(workspace: Path, *overrides: str) -> list[str]:
    return [f"data.cache_dir={workspace / 'data'}", f"work_dir={workspace / 'stages'}", *overrides]


def predict_cli(workspace: Path, *overrides: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "hybrid.predict", f"hydra.run.dir={workspace / 'outputs'}"]
    return subprocess.run(
        command + _overrides(workspace, *overrides),
        cwd=workspace,
        env=train_env(_uri(workspace)),
        capture_output=True,
        text=True,
        timeout=300,
    )


def predict_in_process(workspace: Path, *overrides: str) -> dict:
    """The same as the CLI without a new interpreter: compose, validate, run."""
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        cfg = compose("config", overrides=_overrides(workspace, *overrides))
    config = to_config(cfg)
    selected = next((o.split("=", 1)[1] for o in overrides if o.startswith("row=")), None)
    row = check_predict_config(config, selected)
    tracker = Tracker(_uri(workspace), config.tracking.experiment, None, "predict-stage/seed0", {})
    try:
        return run_predict(config, row, OmegaConf.to_yaml(cfg), list(overrides), tracker)
    finally:
        tracker.close()


def _predict_run(workspace: Path, run_id: str):
    client = MlflowClient(_uri(workspace))
    run = client.get_run(run_id)
    local = Path(client.download_artifacts(run_id, "predict", str(workspace / "artifacts" / run_id)))
    return run, json.loads((local / "manifest.json").read_text()), local


def _h5(path: Path) -> np.ndarray:
    with h5py.File(path, "r") as file:
        return file["argoverse_forecasting"][:]


def test_cv_on_av1_predicts_the_test_obs_folder_into_the_leaderboard_h5(workspace: Path, av1_root: Path):
    output = workspace / "files" / "cv.h5"
    result = predict_cli(workspace, "row=cv", "data=av1", f"data.root={av1_root}", f"predict.output={output}")
    assert result.returncode == 0, result.stderr[-4000:]
    ids = sorted(int(path.stem) for path in (av1_root / "test_obs").iterdir())
    table = _h5(output)
    assert table.shape == (len(ids) * 6 * 30, 4) and sorted(set(table[:, 0].astype(int))) == ids
    assert np.allclose(table[:, 3].reshape(len(ids), 6, 30)[:, :, 0].sum(axis=1), 1.0)
    run_id = result.stdout.strip().rsplit(" ", 1)[-1]
    run, manifest, local = _predict_run(workspace, run_id)
    assert run.info.status == "FINISHED" and run.data.tags["predicted_row"] == "cv"
    assert run.data.tags["mlflow.source.name"] == "python -m hybrid.predict"  # the runs table's Source column
    parent = MlflowClient(_uri(workspace)).get_run(run.data.tags["mlflow.parentRunId"])
    assert parent.data.tags["mlflow.source.name"] == "python -m hybrid.predict"
    assert (manifest["row"], manifest["count"], sorted(manifest["ids"])) == ("cv", len(ids), ids)
    assert manifest["sha256"] == hashlib.sha256(output.read_bytes()).hexdigest()
    assert (local / "cv.h5").read_bytes() == output.read_bytes()
    assert not list(output.parent.glob(".*tmp"))


def test_cv_on_av2_writes_a_parquet_that_av2_reads_back(workspace: Path, shared_data: Path):
    pytest.importorskip("av2")
    from av2.datasets.motion_forecasting.eval.submission import ChallengeSubmission

    output = workspace / "files" / "cv.parquet"
    root = shared_data / "av2" / "forecasting"
    result = predict_cli(workspace, "row=cv", "data=av2", f"data.root={root}", f"predict.output={output}")
    assert result.returncode == 0, result.stderr[-4000:]
    submission = ChallengeSubmission.from_parquet(output)
    assert sorted(submission.predictions) == sorted(path.name for path in root.iterdir())
    for probabilities, trajectories in submission.predictions.values():
        assert np.isclose(probabilities.sum(), 1.0) and all(t.shape == (6, 60, 2) for t in trajectories.values())


def test_dl_row_predicts_with_the_trained_stage_by_config_hash_or_by_run_id(workspace: Path, av1_root: Path):
    learned = ["row=dl", "data=av1", f"data.root={av1_root}", *TINY, "trainer.max_epochs=1"]
    by_hash = workspace / "files" / "dl_hash.h5"
    missing = predict_cli(workspace, *learned, f"predict.output={by_hash}")
    assert missing.returncode == MissingTrainedStage.exit_code, missing.stderr[-3000:]
    assert missing.stderr.count("hybrid.predict: error:") == 1 and "Traceback" not in missing.stderr
    named = shlex.join(["python", "-m", "hybrid.train", *_overrides(workspace, *learned)])  # predict.* left out
    assert named in missing.stderr and "predict.run_id" in missing.stderr
    assert not by_hash.exists()

    trained = run_train(workspace, _uri(workspace), *_overrides(workspace, *learned)[2:])
    assert trained.returncode == 0, trained.stderr[-4000:]
    manifest = predict_in_process(workspace, *learned, f"predict.output={by_hash}")
    assert manifest["trained_stage"]["dl_stage"].startswith(str(workspace / "stages" / "dl"))

    dl_run = next(r for r in experiment_runs(_uri(workspace), "hybrid") if r.data.tags.get("stage") == "dl")
    by_run = workspace / "files" / "dl_run.h5"
    flat_test_obs = av1_root / "test_obs"  # another data.root: another config hash, so only the run id finds it
    result = predict_cli(
        workspace,
        "row=dl",
        "data=av1",
        f"data.root={flat_test_obs}",
        f"predict.output={by_run}",
        f"predict.run_id={dl_run.info.run_id}",
    )
    assert result.returncode == 0, result.stderr[-4000:]
    # the same checkpoint on the same sequences, predicted in this process and in the CLI's: once (a serial run of the
    # whole suite) they differed in the last float32 bits, 6e-5 m at 1 km coordinates and 2e-8 in a probability
    np.testing.assert_allclose(_h5(by_run), _h5(by_hash), rtol=0, atol=1e-3)
    probabilities = _h5(by_hash)[:, 3].reshape(-1, 6, 30)[:, :, 0]
    assert np.allclose(probabilities.sum(axis=1), 1.0) and probabilities.std() > 0  # the model's, not uniform


def test_dl_ensemble_row_predicts_with_every_member_by_config_hash_or_by_run_id(workspace: Path, av1_root: Path):
    data = ["data=av1", f"data.root={av1_root}", *TINY, "trainer.max_epochs=1"]
    single = run_train(workspace, _uri(workspace), *_overrides(workspace, "row=dl", *data)[2:])
    assert single.returncode == 0, single.stderr[-4000:]
    by_hash = workspace / "files" / "ensemble_hash.h5"
    missing = predict_cli(workspace, "row=dl_ensemble", *data, f"predict.output={by_hash}")
    assert missing.returncode == MissingTrainedStage.exit_code, missing.stderr[-3000:]
    named = shlex.join(["python", "-m", "hybrid.train", *_overrides(workspace, "row=dl_ensemble", *data)])
    assert "no trained DL (seed 100) stage" in missing.stderr and named in missing.stderr
    assert not by_hash.exists()

    trained = run_train(workspace, _uri(workspace), *_overrides(workspace, "row=dl_ensemble", *data)[2:])
    assert trained.returncode == 0, trained.stderr[-4000:]
    result = predict_cli(workspace, "row=dl_ensemble", *data, f"predict.output={by_hash}")
    assert result.returncode == 0, result.stderr[-4000:]
    _, manifest, _ = _predict_run(workspace, result.stdout.strip().rsplit(" ", 1)[-1])
    assert manifest["row"] == "dl_ensemble" and sorted(manifest["trained_stage"]) == ["dl_stage", "dl_stage_seed100"]
    single_file = workspace / "files" / "ensemble_member0.h5"
    assert predict_cli(workspace, "row=dl", *data, f"predict.output={single_file}").returncode == 0
    assert not np.allclose(_h5(by_hash), _h5(single_file))  # the fusion, not member 0 alone

    runs = experiment_runs(_uri(workspace), "hybrid")
    ensemble_run = next(r for r in runs if r.data.tags.get("row") == "dl_ensemble")
    by_run = workspace / "files" / "ensemble_run.h5"
    flat_test_obs = av1_root / "test_obs"  # another data.root: another config hash, so only the run id finds it
    result = predict_cli(
        workspace,
        "row=dl_ensemble",
        "data=av1",
        f"data.root={flat_test_obs}",
        f"predict.output={by_run}",
        f"predict.run_id={ensemble_run.info.run_id}",
    )
    assert result.returncode == 0, result.stderr[-4000:]
    np.testing.assert_allclose(_h5(by_run), _h5(by_hash), rtol=0, atol=1e-3)
