"""MLflow conventions, in one place: URI, experiments, parent/child runs, what every run records.

Runs are driven through `MlflowClient` with explicit run ids rather than mlflow's global active
run, so that jobs sharing one process (Hydra's basic launcher) never leak state into each other.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import statistics
import subprocess
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import mlflow
import requests
from mlflow.entities import Dataset, DatasetInput, InputTag, Metric, Param, RunStatus, RunTag
from mlflow.tracking import MlflowClient
from mlflow.utils.mlflow_tags import (
    MLFLOW_DATASET_CONTEXT,
    MLFLOW_GIT_COMMIT,
    MLFLOW_PARENT_RUN_ID,
    MLFLOW_RUN_NAME,
    MLFLOW_SOURCE_NAME,
    MLFLOW_SOURCE_TYPE,
)

from hybrid.core.errors import UserError
from hybrid.core.files import file_lock

DEFAULT_URI = "sqlite:///mlflow.db"
ERROR_TAG = "error"  # on a parent run: why its job (or one job of its sweep) failed

log = logging.getLogger(__name__)
_MAX_BATCH = 900  # MLflow's log_batch accepts at most 1000 entries
# MLflow's UI opens an experiment of this kind on its runs table (the default kind opens a GenAI traces page)
EXPERIMENT_TAGS = {"mlflow.experimentKind": "custom_model_development"}
DATASET_DIGEST_LENGTH = 36  # MLflow refuses longer dataset digests
SOURCE_NAME = "python -m hybrid.train"  # the runs table's Source column
# the final metrics every row logs, in the order a reader compares them (README "MLflow conventions")
HEADLINE_METRICS = ("minADE", "minFDE", "MR", "brier_minFDE", "DAC", "collision_rate", "overlap_rate", "feasible_rate")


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
            return client.create_experiment(
                experiment, artifact_location=artifact_location(uri, experiment), tags=EXPERIMENT_TAGS
            )
        except mlflow.exceptions.MlflowException:  # another host created it first (a shared server)
            return client.get_experiment_by_name(experiment).experiment_id


def artifact_location(uri: str, experiment: str) -> str | None:
    """Artifacts of a sqlite store live beside its file (`<dir>/mlruns/<experiment>`), not in whichever
    directory the process started in; a server (or any other store) picks its own artifact root."""
    database = sqlite_path(uri)
    if database is None:
        return None
    return (database.resolve().parent / "mlruns" / experiment).as_uri()


def run_name(row: str, seed: int) -> str:
    """`<row>/seed<k>`: the name a reader sees in the runs table."""
    return f"{row}/seed{seed}"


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
        elif value is not None:  # an unset option is no param, never the string "None"
            flat[name] = str(value)[:500]
    return flat


PIPELINE_OUTPUTS = ("dvc.lock", "metrics", "reports", "results")  # written by `dvc repro`, not code
PACKAGE_DIR = Path(__file__).resolve().parent


def git_state(source: Path = PACKAGE_DIR) -> dict[str, str]:
    """The commit of the checkout that holds `source` (this package), wherever the command was started from."""

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], capture_output=True, text=True, timeout=10, cwd=source).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD") or "unknown"
    # what the pipeline itself rewrites while it runs (dvc.lock, the tables) leaves the source clean
    outputs = [f":(top,exclude){path}" for path in PIPELINE_OUTPUTS]
    dirty = bool(git("status", "--porcelain", "--untracked-files=no", "--", ":(top)", *outputs))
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


def source_tags(commit: str) -> dict[str, str]:
    """The tags MLflow's runs table reads for its Source and Version columns."""
    return {MLFLOW_SOURCE_NAME: SOURCE_NAME, MLFLOW_SOURCE_TYPE: "LOCAL", MLFLOW_GIT_COMMIT: commit}


def dataset_input(name: str, digest: str, source: str, profile: Mapping[str, int], context: str) -> DatasetInput:
    """A dataset as MLflow records it (the runs table's Dataset column), its digest the manifest hash
    (its first 36 characters, the most MLflow stores; the full hash is the `data_manifest` tag)."""
    dataset = Dataset(
        name=name,
        digest=digest[:DATASET_DIGEST_LENGTH],
        source_type="local",
        source=json.dumps({"uri": source}),
        profile=json.dumps(dict(profile)),
    )
    return DatasetInput(dataset, tags=[InputTag(MLFLOW_DATASET_CONTEXT, context)])


class Tracker:
    """The runs of one job: a parent (the sweep's, or the job's own) and one child run per table row."""

    def __init__(
        self,
        uri: str,
        experiment: str,
        parent_run_id: str | None,
        parent_name: str,
        parent_tags: Mapping[str, str],
    ) -> None:
        self.uri = uri
        self.experiment = experiment
        self.client = open_client(uri)
        self.experiment_id = prepare_experiment(uri, experiment)
        self.owns_parent = parent_run_id is None
        if parent_run_id is None:
            mark_dead_runs(self.client, self.experiment_id)
            tags = {**parent_tags, **process_tags(), **source_tags(git_state()["git_commit"])}
            info = self.client.create_run(self.experiment_id, run_name=parent_name, tags=tags).info
            parent_run_id = info.run_id
        self.parent = Run(self.client, parent_run_id)

    @contextmanager
    def row_run(
        self,
        row: str,
        seed: int,
        tags: Mapping[str, str],
        config: Mapping[str, Any],
        config_yaml: str,
        dataset: DatasetInput | None = None,
    ) -> Iterator[Run]:
        """A child run `<row>/seed<k>` for one table row; it ends FINISHED, or FAILED if the body raises."""
        state = git_state()
        all_tags = {
            MLFLOW_PARENT_RUN_ID: self.parent.run_id,
            "row": row,
            "seed": str(seed),
            **tags,
            **state,
            **source_tags(state["git_commit"]),
            **process_tags(),
        }
        info = self.client.create_run(self.experiment_id, run_name=run_name(row, seed), tags=all_tags).info
        run = Run(self.client, info.run_id)
        try:
            run.log_params(flatten(config))
            run.set_tags(hardware())
            if dataset is not None:
                self._log_dataset(run.run_id, dataset)
            run.log_text(config_yaml, "config.yaml")
            run.log_text(pip_freeze(), "pip_freeze.txt")
            yield run
        except BaseException as error:
            if lost_server(self.uri, error) is None:  # else the run stays RUNNING until a rerun marks it KILLED
                self.client.set_terminated(run.run_id, RunStatus.to_string(RunStatus.FAILED))
            raise
        self.client.set_terminated(run.run_id, RunStatus.to_string(RunStatus.FINISHED))

    def _log_dataset(self, run_id: str, dataset: DatasetInput) -> None:
        """MLflow creates a dataset's record on its first use: two processes logging the same dataset at once
        race on its unique key. A sqlite store takes its lock; a server is asked again after a lost race, when
        the record exists and the run is linked to it."""
        with store_lock(self.uri):
            try:
                self.client.log_inputs(run_id, datasets=[dataset])
            except mlflow.exceptions.MlflowException as error:
                if "UNIQUE constraint failed" not in str(error) and "IntegrityError" not in str(error):
                    raise
                self.client.log_inputs(run_id, datasets=[dataset])

    def finished_row(
        self, row: str, hash_tag: str, value: str, this_parent_only: bool = False
    ) -> dict[str, float] | None:
        """The metrics of a finished run of this row whose `hash_tag` tag is `value`, if one exists (in the
        experiment, or only among the children of this job's parent)."""
        filters = [f"tags.row = '{row}'", f"tags.{hash_tag} = '{value}'", "attributes.status = 'FINISHED'"]
        if this_parent_only:
            filters.append(f"tags.`{MLFLOW_PARENT_RUN_ID}` = '{self.parent.run_id}'")
        runs = self.client.search_runs(
            [self.experiment_id],
            filter_string=" and ".join(filters),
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


def child_metrics(client: MlflowClient, experiment_id: str, parent_run_id: str) -> dict[str, list[dict[str, float]]]:
    """The final metrics of every finished child of a parent run, grouped by row (one entry per seed)."""
    runs = client.search_runs(
        [experiment_id],
        filter_string=f"tags.`{MLFLOW_PARENT_RUN_ID}` = '{parent_run_id}' and attributes.status = 'FINISHED'",
        max_results=5000,
        order_by=["attributes.start_time ASC"],
    )
    by_row: dict[str, list[dict[str, float]]] = {}
    for run in runs:
        by_row.setdefault(run.data.tags.get("row", run.data.tags.get(MLFLOW_RUN_NAME, "?")), []).append(
            dict(run.data.metrics)
        )
    return by_row


RECORDING_ARTIFACT = "rerun/rollouts.rrd"


@dataclass(frozen=True)
class Recording:
    """Where a run's rerun recording is: its run and the artifact's own URI (a local path for a local store)."""

    run_id: str
    artifact_uri: str

    @property
    def local_path(self) -> str | None:
        """The file itself, when the store keeps its artifacts on this machine; None for a server's."""
        parsed = urllib.parse.urlparse(self.artifact_uri)
        if parsed.scheme == "file":
            return urllib.request.url2pathname(parsed.path)
        return self.artifact_uri if parsed.scheme == "" else None


def recording_runs(client: MlflowClient, experiment_id: str, parent_run_id: str) -> dict[str, Recording]:
    """Run name → recording, for the children of a parent that hold a rerun recording."""
    runs = client.search_runs(
        [experiment_id], filter_string=f"tags.`{MLFLOW_PARENT_RUN_ID}` = '{parent_run_id}'", max_results=5000
    )
    return {
        run.info.run_name: Recording(run.info.run_id, f"{run.info.artifact_uri.rstrip('/')}/{RECORDING_ARTIFACT}")
        for run in runs
        if any(a.path == RECORDING_ARTIFACT for a in client.list_artifacts(run.info.run_id, "rerun"))
    }


def where_to_look(uri: str, experiment: str, parent_run_id: str, recordings: Mapping[str, Recording]) -> str:
    """What a user types next: the experiment and parent run, the UI command, and for each recording its
    artifact path (opened as it is with `rerun` where the store is local) and the download that works anywhere."""
    lines = [
        f"experiment: {experiment}    parent run: {parent_run_id}",
        f"browse:     {ui_command(uri)}",
    ]
    for name, recording in recordings.items():
        lines.append(f"recording:  {name} (run {recording.run_id}): {recording.artifact_uri}")
        if recording.local_path is not None:
            lines.append(f"            rerun {recording.local_path}")
        download = f"MLFLOW_TRACKING_URI={uri} mlflow artifacts download -r {recording.run_id} -a {RECORDING_ARTIFACT}"
        lines.append(f"            {download} -d . && rerun rollouts.rrd")
    return "\n".join(lines)


def ui_command(uri: str) -> str:
    """The README's fast-starting `mlflow ui` for a local store; a server is browsed at its own address."""
    if uri.startswith(("http://", "https://")):
        return uri
    return f"MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false mlflow ui --workers 1 --backend-store-uri {uri}"


def aggregate_table(by_row: Mapping[str, list[Mapping[str, float]]]) -> str:
    """Mean ± sample std over seeds of each row's headline metrics, as a markdown table."""
    header = ["row", "n", *HEADLINE_METRICS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row, seeds in by_row.items():
        cells = [row, str(len(seeds))]
        for metric in HEADLINE_METRICS:
            values = [m[f"val_{metric}"] for m in seeds if f"val_{metric}" in m]
            if not values:
                cells.append("—")
                continue
            mean = statistics.fmean(values)
            spread = f" ± {statistics.stdev(values):.3f}" if len(values) > 1 else ""
            cells.append(f"{mean:.3f}{spread}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
