"""MLflow conventions: URI precedence, experiment creation, child runs with tags, params and status."""

from __future__ import annotations

import pytest
from mlflow.tracking import MlflowClient

from hybrid.tracking.runs import Tracker, TrackingUnavailable, flatten, prepare_experiment, tracking_uri


def test_uri_precedence(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert tracking_uri(None) == "sqlite:///mlflow.db"
    assert tracking_uri("sqlite:///x.db") == "sqlite:///x.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///env.db")
    assert tracking_uri("sqlite:///x.db") == "sqlite:///env.db"


def test_unreachable_server_fails_before_work():
    with pytest.raises(TrackingUnavailable, match="unreachable"):
        prepare_experiment("http://127.0.0.1:9", "x")


def test_flatten_nested_config():
    assert flatten({"a": {"b": 1, "c": {"d": "x"}}, "e": [1, 2]}) == {"a.b": "1", "a.c.d": "x", "e": "[1, 2]"}


def test_row_runs_are_children_with_tags_params_and_status(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = Tracker(uri, "table", None, "job")
    with tracker.row_run(
        "cv", {"ablation": "t", "seed": "0"}, {"seed": 0, "data": {"name": "synthetic"}}, "seed: 0\n"
    ) as run:
        run.log_metrics({"val_minADE": 1.5, "absent": None})
    with pytest.raises(RuntimeError), tracker.row_run("broken", {}, {}, ""):
        raise RuntimeError("boom")
    tracker.close()

    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("table")
    runs = {r.data.tags["mlflow.runName"]: r for r in client.search_runs([experiment.experiment_id])}
    assert set(runs) == {"job", "cv", "broken"}
    child = runs["cv"]
    assert child.data.tags["mlflow.parentRunId"] == runs["job"].info.run_id
    assert child.data.tags["row"] == "cv" and child.data.tags["seed"] == "0"
    assert {"git_commit", "git_dirty", "hw_cpu_count"} <= set(child.data.tags)
    assert child.data.params["data.name"] == "synthetic"
    assert child.data.metrics == {"val_minADE": 1.5}
    assert child.info.status == "FINISHED" and runs["broken"].info.status == "FAILED"
    artifacts = {a.path for a in client.list_artifacts(child.info.run_id)}
    assert {"config.yaml", "pip_freeze.txt"} <= artifacts
