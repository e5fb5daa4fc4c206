"""MLflow conventions: URI precedence, experiment creation, child runs with tags, params and status."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from hybrid.tracking.runs import (
    Recording,
    Tracker,
    TrackingUnavailable,
    aggregate_table,
    child_metrics,
    dataset_input,
    flatten,
    git_state,
    prepare_experiment,
    recording_runs,
    tracking_uri,
    where_to_look,
)


def test_uri_precedence(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert tracking_uri(None) == "sqlite:///mlflow.db"
    assert tracking_uri("sqlite:///x.db") == "sqlite:///x.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///env.db")
    assert tracking_uri("sqlite:///x.db") == "sqlite:///env.db"


def test_unreachable_server_fails_before_work():
    with pytest.raises(TrackingUnavailable, match="unreachable"):
        prepare_experiment("http://127.0.0.1:9", "x")


def test_flatten_nested_config_drops_unset_options():
    flat = flatten({"a": {"b": 1, "c": {"d": "x"}}, "e": [1, 2], "unset": None})
    assert flat == {"a.b": "1", "a.c.d": "x", "e": "[1, 2]"}


def test_row_runs_are_named_children_with_tags_params_dataset_and_status(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}"
    (tmp_path / "store").mkdir()
    tracker = Tracker(uri, "table", None, "baseline-stage/seed3", {"stage": "baseline", "seed": "3"})
    dataset = dataset_input("synthetic", "abc123", "/data/cache", {"val_scenes": 4}, "val")
    with tracker.row_run(
        "cv", 3, {"stage": "baseline"}, {"seed": 3, "data": {"name": "synthetic"}}, "seed: 3\n", dataset
    ) as run:
        run.log_metrics({"val_minADE": 1.5, "absent": None})
    with pytest.raises(RuntimeError), tracker.row_run("broken", 3, {}, {}, ""):
        raise RuntimeError("boom")
    tracker.close()

    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("table")
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"  # the UI opens its runs table
    runs = {r.info.run_name: r for r in client.search_runs([experiment.experiment_id])}
    assert set(runs) == {"baseline-stage/seed3", "cv/seed3", "broken/seed3"}
    child = runs["cv/seed3"]
    assert child.data.tags["mlflow.parentRunId"] == runs["baseline-stage/seed3"].info.run_id
    assert child.data.tags["row"] == "cv" and child.data.tags["seed"] == "3" == child.data.params["seed"]
    assert "None" not in child.data.tags.values() and "None" not in runs["baseline-stage/seed3"].data.tags.values()
    assert {"git_commit", "git_dirty", "hw_cpu_count", "mlflow.source.name", "mlflow.source.git.commit"} <= set(
        child.data.tags
    )
    assert child.data.params["data.name"] == "synthetic"
    assert child.data.metrics == {"val_minADE": 1.5}
    assert child.info.status == "FINISHED" and runs["broken/seed3"].info.status == "FAILED"
    (logged,) = child.inputs.dataset_inputs
    assert (logged.dataset.name, logged.dataset.digest) == ("synthetic", "abc123")
    assert {(t.key, t.value) for t in logged.tags} == {("mlflow.data.context", "val")}
    artifacts = {a.path for a in client.list_artifacts(child.info.run_id)}
    assert {"config.yaml", "pip_freeze.txt"} <= artifacts
    # the artifacts lie beside the store, never in the directory the process started in
    assert (tmp_path / "store" / "mlruns" / "table").is_dir()
    assert not (tmp_path / "mlruns").exists()


def test_finished_row_can_be_limited_to_this_parent(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    earlier = Tracker(uri, "table", None, "earlier", {})
    with earlier.row_run("spline", 0, {"reference_hash": "h"}, {}, "") as run:
        run.log_metrics({"val_minADE": 0.1})
    earlier.close()
    later = Tracker(uri, "table", None, "later", {})
    assert later.finished_row("spline", "reference_hash", "h") == {"val_minADE": 0.1}
    assert later.finished_row("spline", "reference_hash", "h", this_parent_only=True) is None
    assert later.finished_row("spline", "reference_hash", "other") is None
    assert later.finished_row("spline", "config_hash", "h") is None
    with later.row_run("spline", 0, {"reference_hash": "h"}, {}, "") as run:
        run.log_metrics({"val_minADE": 0.2})
    assert later.finished_row("spline", "reference_hash", "h", this_parent_only=True) == {"val_minADE": 0.2}


def test_aggregate_table_is_mean_and_std_over_a_parents_children(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = Tracker(uri, "table", None, "table-sweep", {})
    for seed, (vanilla, spline) in enumerate([(1.0, 0.1), (2.0, 0.1), (3.0, 0.1)]):
        for row, value in (("vanilla", vanilla), ("spline", spline)):
            with tracker.row_run(row, seed, {}, {}, "") as run:
                run.log_metrics({"val_minADE": value})
    tracker.close()
    by_row = child_metrics(tracker.client, tracker.experiment_id, tracker.parent.run_id)
    assert {row: len(seeds) for row, seeds in by_row.items()} == {"vanilla": 3, "spline": 3}
    lines = aggregate_table(by_row).splitlines()
    assert lines[0].startswith("| row | n | minADE | minFDE |")
    assert lines[2].startswith("| vanilla | 3 | 2.000 ± 1.000 | — |")
    assert lines[3].startswith("| spline | 3 | 0.100 ± 0.000 | — |")


def test_where_to_look_names_the_parent_the_ui_and_each_recording(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = Tracker(uri, "table", None, "rl-stage/seed0", {})
    with tracker.row_run("transformer", 0, {}, {}, "") as run:
        run.log_text("rrd bytes", "rerun/rollouts.rrd")
    with tracker.row_run("spline", 0, {}, {}, ""):
        pass
    tracker.close()
    recordings = recording_runs(tracker.client, tracker.experiment_id, tracker.parent.run_id)
    assert list(recordings) == ["transformer/seed0"] and recordings["transformer/seed0"].run_id == run.run_id
    path = recordings["transformer/seed0"].local_path
    assert path is not None and Path(path).read_text() == "rrd bytes"  # the artifact itself, where the store keeps it
    text = where_to_look(uri, "table", tracker.parent.run_id, recordings)
    assert f"parent run: {tracker.parent.run_id}" in text
    assert f"mlflow ui --workers 1 --backend-store-uri {uri}" in text
    assert f"recording:  transformer/seed0 (run {run.run_id}): {recordings['transformer/seed0'].artifact_uri}" in text
    assert f"rerun {path}\n" in text
    assert f"MLFLOW_TRACKING_URI={uri} mlflow artifacts download -r {run.run_id} -a rerun/rollouts.rrd" in text
    server = Recording(run.run_id, "mlflow-artifacts:/1/abc/artifacts/rerun/rollouts.rrd")
    assert server.local_path is None  # a server's artifact: downloaded, not opened in place
    assert "rerun mlflow-artifacts" not in where_to_look("http://host:5000", "table", "p", {"r/seed0": server})


def test_a_checkout_is_dirty_when_its_source_changed_not_when_the_pipeline_rewrote_its_outputs(tmp_path: Path):
    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "hybrid").mkdir()
    (tmp_path / "metrics").mkdir()
    for name in ("hybrid/stages.py", "dvc.lock", "metrics/main_table.json"):
        (tmp_path / name).write_text("before\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "base")
    source = tmp_path / "hybrid"
    assert git_state(source)["git_dirty"] == "false"
    (tmp_path / "dvc.lock").write_text("after\n")  # what `dvc repro` rewrites while the rows run
    (tmp_path / "metrics" / "main_table.json").write_text("after\n")
    assert git_state(source)["git_dirty"] == "false"
    (tmp_path / "hybrid" / "stages.py").write_text("after\n")
    assert git_state(source)["git_dirty"] == "true"
