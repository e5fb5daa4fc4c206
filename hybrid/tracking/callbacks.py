"""Hydra callback: one MLflow parent run per multirun, created before any job starts."""

from __future__ import annotations

import os
from typing import Any

from hydra.experimental.callback import Callback
from mlflow.entities import RunStatus
from omegaconf import DictConfig

from hybrid.errors import exit_on_user_error
from hybrid.tracking.runs import ERROR_TAG, mark_dead_runs, open_client, prepare_experiment, process_tags, tracking_uri

PARENT_RUN_ENV = "HYBRID_MLFLOW_PARENT_RUN_ID"


class MlflowSweepCallback(Callback):
    """Creates the store, the experiment and the sweep's parent run once, then hands the parent's id
    to every job through the environment (inherited by joblib, submitit and SLURM workers)."""

    @exit_on_user_error("hybrid.train")
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        uri = tracking_uri(config.tracking.uri)
        experiment = config.tracking.experiment
        client = open_client(uri)
        experiment_id = prepare_experiment(uri, experiment)
        killed = mark_dead_runs(client, experiment_id)
        if killed:
            print(f"[hybrid] marked {killed} run(s) left RUNNING by a killed process as KILLED")
        tags = {"sweep": "true", "ablation": str(config.tracking.ablation), "profile": config.profile_name}
        tags.update(process_tags())
        run = client.create_run(experiment_id, run_name=f"{experiment}-sweep", tags=tags)
        os.environ[PARENT_RUN_ENV] = run.info.run_id

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """FINISHED, unless a job recorded an error on the parent (a job in another process cannot
        end the sweep itself, so its failure is read back from the run)."""
        run_id = os.environ.pop(PARENT_RUN_ENV, None)
        if run_id is not None:
            client = open_client(tracking_uri(config.tracking.uri))
            failed = ERROR_TAG in client.get_run(run_id).data.tags
            client.set_terminated(run_id, RunStatus.to_string(RunStatus.FAILED if failed else RunStatus.FINISHED))
