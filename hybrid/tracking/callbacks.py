"""Hydra callback: one MLflow parent run per multirun, created before any job starts."""

from __future__ import annotations

import os
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.entities import RunStatus
from omegaconf import DictConfig

from hybrid.core.console import quiet_console
from hybrid.core.errors import exit_on_user_error
from hybrid.tracking.runs import (
    ERROR_TAG,
    Run,
    aggregate_table,
    child_metrics,
    git_state,
    mark_dead_runs,
    open_client,
    prepare_experiment,
    process_tags,
    recording_runs,
    source_tags,
    tracking_uri,
    where_to_look,
)

AGGREGATE_ARTIFACT = "aggregate.md"

PARENT_RUN_ENV = "HYBRID_MLFLOW_PARENT_RUN_ID"


class MlflowSweepCallback(Callback):
    """Creates the store, the experiment and the sweep's parent run once, then hands the parent's id
    to every job through the environment (inherited by joblib, submitit and SLURM workers)."""

    @exit_on_user_error("hybrid.train")
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        quiet_console()
        uri = tracking_uri(config.tracking.uri)
        experiment = config.tracking.experiment
        client = open_client(uri)
        experiment_id = prepare_experiment(uri, experiment)
        killed = mark_dead_runs(client, experiment_id)
        if killed:
            print(f"[hybrid] marked {killed} run(s) left RUNNING by a killed process as KILLED")
        tags = {
            "sweep": "true",
            "profile": config.profile_name,
            **process_tags(),
            **source_tags(git_state()["git_commit"]),
        }
        if config.tracking.ablation is not None:
            tags["ablation"] = config.tracking.ablation
        run = client.create_run(experiment_id, run_name=f"{experiment}-sweep", tags=tags)
        os.environ[PARENT_RUN_ENV] = run.info.run_id

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """The sweep's one aggregate table (mean ± std per row over its jobs), printed and logged on the
        parent, then where to look. The parent ends FINISHED, unless a job recorded an error on it (a job
        in another process cannot end the sweep itself, so its failure is read back from the run)."""
        run_id = os.environ.pop(PARENT_RUN_ENV, None)
        if run_id is None:
            return
        uri = tracking_uri(config.tracking.uri)
        client = open_client(uri)
        parent = client.get_run(run_id)
        experiment_id = parent.info.experiment_id
        table = aggregate_table(child_metrics(client, experiment_id, run_id))
        Run(client, run_id).log_text(table, AGGREGATE_ARTIFACT)
        failed = ERROR_TAG in parent.data.tags
        client.set_terminated(run_id, RunStatus.to_string(RunStatus.FAILED if failed else RunStatus.FINISHED))
        experiment = config.tracking.experiment
        print(f"\n{experiment}: mean ± std over the sweep's seeds\n{table}")
        print(where_to_look(uri, experiment, run_id, recording_runs(client, experiment_id, run_id)))
