"""Hydra callback: one MLflow parent run per multirun, created before any job starts."""

from __future__ import annotations

import os
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.entities import RunStatus
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from hybrid.tracking.runs import mark_dead_runs, prepare_experiment, process_tags, tracking_uri

PARENT_RUN_ENV = "HYBRID_MLFLOW_PARENT_RUN_ID"


class MlflowSweepCallback(Callback):
    """Creates the store, the experiment and the sweep's parent run once, then hands the parent's id
    to every job through the environment (inherited by joblib, submitit and SLURM workers)."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        uri = tracking_uri(config.tracking.uri)
        experiment = config.tracking.experiment
        client = MlflowClient(uri)
        experiment_id = prepare_experiment(uri, experiment)
        killed = mark_dead_runs(client, experiment_id)
        if killed:
            print(f"[hybrid] marked {killed} run(s) left RUNNING by a killed process as KILLED")
        tags = {"sweep": "true", "ablation": str(config.tracking.ablation), "profile": config.profile_name}
        tags.update(process_tags())
        run = client.create_run(experiment_id, run_name=f"{experiment}-sweep", tags=tags)
        os.environ[PARENT_RUN_ENV] = run.info.run_id

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        run_id = os.environ.pop(PARENT_RUN_ENV, None)
        if run_id is not None:
            client = MlflowClient(tracking_uri(config.tracking.uri))
            client.set_terminated(run_id, RunStatus.to_string(RunStatus.FINISHED))
