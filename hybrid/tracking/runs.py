"""MLflow conventions, in one place: URI, experiments, parent/child runs, what every run records.

Runs are driven through `MlflowClient` with explicit run ids rather than mlflow's global active
run, so that jobs sharing one process (Hydra's basic launcher) never leak state into each other.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import subprocess
import time
import urllib.request
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import mlflow
import requests
from mlflow.entities import Metric, Param, RunStatus, RunTag
from mlflow.tracking import MlflowClient

from hybrid.errors import UserError
from hybrid.files import file_lock

DEFAULT_URI = "sqlite:///mlflow.db"
ERROR_TAG = "error"  # on a parent run: why its job (or one job of its sweep) failed

log = logging.getLogger(__name__)
_MAX_BATCH = 900  # MLflow's log_batch accepts at most 1000 entries


class TrackingUnavailable(UserError, RuntimeError):
    """The tracking server cannot be reached: fail before any work starts."""

    exit_code = 4
    hint = (
        "start the server or point MLFLOW_TRACKING_URI at a reachable one, then rerun the same command: "
        "finished rows are skipped and training resumes from its checkpoints"
    )


def tracking_uri(configured: str | None = None) -> str:
    """`$MLFLOW_TRACKING_URI` wins, then the config, then a sqlite file in the working directory."""
    return os.environ.get("MLFLOW_TRACKING_URI") or configured or DEFAULT_URI


def sqlite_path(uri: str) -> Path | None:
    """The database file of a `sqlite:///` URI (relative to the working directory, or absolute)."""
    return Path(uri.removeprefix("sqlite:///")) if uri.startswith("sqlite:///") else None


def check_reachable(uri: str) -> None:
    """A tracking server must answer its health check; file and sqlite stores always can."""
    if not uri.startswith(("http://", "https://")):
        return
    try:
        with urllib.request.urlopen(f"{uri.rstrip('/')}/health", timeout=5):
            pass
    except OSError as error:
        raise TrackingUnavailable(f"MLflow tracking server {uri} is unreachable: {error}") from error


def lost_server(uri: str, error: BaseException) -> TrackingUnavailable | None:
    """The error of a request that failed after MLflow's own retries (MLFLOW_HTTP_REQUEST_MAX_RETRIES,
    7 by default, backing off 2 s doubling to 120 s: about 4 minutes), as the message the user needs."""
    if not uri.startswith(("http://", "https://")):
        return None
    cause: BaseException | None = error
    while cause is not None:
        if isinstance(cause, requests.exceptions.RequestException) or (
            isinstance(cause, mlflow.exceptions.MlflowException) and "Max retries exceeded" in str(cause)
        ):
            return TrackingUnavailable(
                f"MLflow tracking server {uri} stopped answering during the run and did not come back "
                f"within MLflow's retries ({type(cause).__name__})"
            )
        cause = cause.__cause__ or cause.__context__
    return None


@contextmanager
def store_lock(uri: str) -> Iterator[None]:
    """Serialise store creation and experiment creation between processes sharing one sqlite file:
    two commands migrating a fresh `mlflow.db` at once make one of them fail inside alembic."""
    path = sqlite_path(uri)
    if path is None:  # a server serialises its own writes
        yield
        return
    with file_lock(path.with_name(f"{path.name}-lock")):
        yield


def open_client(uri: str) -> MlflowClient:
    """A client on a store that exists: created (and migrated) by one process at a time."""
    check_reachable(uri)
    with store_lock(uri):
        return MlflowClient(uri)


def prepare_experiment(uri: str, experiment: str) -> str:
    """Create the store and the experiment once, before parallel jobs race to do it."""
    client = open_client(uri)
    with store_lock(uri):
        found = client.get_experiment_by_name(experiment)
        if found is not None:
            return found.experiment_id
        try:
            return client.create_experiment(experiment)
        except mlflow.exceptions.MlflowException:  # another host created it first (a shared server)
            return client.get_experiment_by_name(experiment).experiment_id


def mark_dead_runs(client: MlflowClient, experiment_id: str) -> int:
    """Runs left RUNNING by a killed process on this host are marked KILLED; returns how many."""
    host = platform.node()
    stale = client.search_runs([experiment_id], filter_string="attributes.status = 'RUNNING'", max_results=5000)
    marked = 0
    for run in stale:
        pid = run.data.tags.get("pid")
        if run.data.tags.get("host") == host and pid is not None and not _alive(int(pid)):
            client.set_terminated(run.info.run_id, RunStatus.to_string(RunStatus.KILLED))
            marked += 1
    return marked


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def process_tags() -> dict[str, str]:
    return {"host": platform.node(), "pid": str(os.getpid())}


def flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config → `{"a.b": "value"}`, as MLflow params."""
    flat: dict[str, str] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = str(value)[:500]
    return flat


def git_state() -> dict[str, str]:
    """The commit of the checkout that holds this package, wherever the command was started from."""
    source = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], capture_output=True, text=True, timeout=10, cwd=source).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD") or "unknown"
    dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    return {"git_commit": commit, "git_dirty": str(dirty).lower()}


def hardware() -> dict[str, str]:
    import torch

    info = {
        "hw_platform": platform.platform(),
        "hw_processor": platform.processor() or platform.machine(),
        "hw_cpu_count": str(os.cpu_count()),
        "hw_torch": torch.__version__,
        "hw_torch_threads": str(torch.get_num_threads()),
    }
    if torch.cuda.is_available():
        info["hw_gpu"] = torch.cuda.get_device_name(0)
    return info


def pip_freeze() -> str:
    lines = sorted(f"{d.metadata['Name']}=={d.version}" for d in metadata.distributions() if d.metadata["Name"])
    return "\n".join(lines) + "\n"


class Run:
    """One MLflow run addressed by id: metrics, params, tags and artifacts."""

    def __init__(self, client: MlflowClient, run_id: str) -> None:
        self.client = client
        self.run_id = run_id

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        stamp = int(time.time() * 1000)
        entries = [Metric(k, float(v), stamp, step) for k, v in metrics.items() if v is not None]
        for start in range(0, len(entries), _MAX_BATCH):
            self.client.log_batch(self.run_id, metrics=entries[start : start + _MAX_BATCH])

    def log_params(self, params: Mapping[str, str]) -> None:
        entries = [Param(k, str(v)) for k, v in params.items()]
        for start in range(0, len(entries), _MAX_BATCH):
            self.client.log_batch(self.run_id, params=entries[start : start + _MAX_BATCH])

    def set_tags(self, tags: Mapping[str, str]) -> None:
        self.client.log_batch(self.run_id, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_text(self, text: str, artifact_file: str) -> None:
        self.client.log_text(self.run_id, text, artifact_file)

    def log_dict(self, data: dict, artifact_file: str) -> None:
        self.log_text(json.dumps(data, indent=2, sort_keys=True, default=str), artifact_file)


class Tracker:
    """The runs of one job: a parent (the sweep's, or the job's own) and one child run per table row."""

    def __init__(self, uri: str, experiment: str, parent_run_id: str | None, job_name: str) -> None:
        self.uri = uri
        self.client = open_client(uri)
        self.experiment_id = prepare_experiment(uri, experiment)
        self.owns_parent = parent_run_id is None
        if parent_run_id is None:
            mark_dead_runs(self.client, self.experiment_id)
            info = self.client.create_run(self.experiment_id, run_name=job_name, tags=process_tags()).info
            parent_run_id = info.run_id
        self.parent = Run(self.client, parent_run_id)

    @contextmanager
    def row_run(self, row: str, tags: Mapping[str, str], config: Mapping[str, Any], config_yaml: str) -> Iterator[Run]:
        """A child run for one table row; it ends FINISHED, or FAILED if the body raises."""
        all_tags = {"mlflow.parentRunId": self.parent.run_id, "row": row, **tags, **git_state(), **process_tags()}
        info = self.client.create_run(self.experiment_id, run_name=row, tags=all_tags).info
        run = Run(self.client, info.run_id)
        try:
            run.log_params(flatten(config))
            run.set_tags(hardware())
            run.log_text(config_yaml, "config.yaml")
            run.log_text(pip_freeze(), "pip_freeze.txt")
            yield run
        except BaseException as error:
            if lost_server(self.uri, error) is None:  # else the run stays RUNNING until a rerun marks it KILLED
                self.client.set_terminated(run.run_id, RunStatus.to_string(RunStatus.FAILED))
            raise
        self.client.set_terminated(run.run_id, RunStatus.to_string(RunStatus.FINISHED))

    def finished_row(self, row: str, config_hash: str) -> dict[str, float] | None:
        """The metrics of a finished run of this row with the same config hash, if one exists."""
        runs = self.client.search_runs(
            [self.experiment_id],
            filter_string=(
                f"tags.row = '{row}' and tags.config_hash = '{config_hash}' and attributes.status = 'FINISHED'"
            ),
            max_results=1,
            order_by=["attributes.start_time DESC"],
        )
        return dict(runs[0].data.metrics) if runs else None

    def close(self) -> None:
        """The job's own parent ends FINISHED; a sweep's parent is ended by the sweep callback."""
        if self.owns_parent:
            self.client.set_terminated(self.parent.run_id, RunStatus.to_string(RunStatus.FINISHED))

    def fail(self, error: BaseException) -> None:
        """Record why the job failed on the parent run and end it FAILED, the sweep's parent included:
        Hydra ends a sweep on the first failed job without calling the sweep callback's end hook."""
        if isinstance(error, TrackingUnavailable) or lost_server(self.uri, error) is not None:
            return  # the store is what failed; the next run marks the dead parent KILLED
        try:
            self.parent.set_tags({ERROR_TAG: f"{type(error).__name__}: {error}"[:5000]})
            self.client.set_terminated(self.parent.run_id, RunStatus.to_string(RunStatus.FAILED))
        except Exception as tracking_error:  # the original error matters more than this one
            log.warning("could not record the failure on run %s: %s", self.parent.run_id, tracking_error)
