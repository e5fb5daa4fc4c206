"""Scale-out on existing engines: submitit (local here, SLURM on a cluster) and Lightning DDP."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from hybrid.config import register_configs
from tests.cli import REPO, TINY, child_runs, experiment_runs, run_train

register_configs()


def _compose_hydra(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        return compose("config", overrides=list(overrides), return_hydra_config=True).hydra


def test_slurm_launcher_extends_the_submitit_schema():
    launcher = _compose_hydra("hydra/launcher=slurm", "hydra.launcher.partition=cpu").launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert (launcher.partition, launcher.gpus_per_node, launcher.max_num_timeout) == ("cpu", 1, 3)
    assert "signal_delay_s" in launcher and "array_parallelism" in launcher  # the plugin's keys are all there
    with pytest.raises(ConfigCompositionException):  # typed by the plugin's schema
        _compose_hydra("hydra/launcher=slurm", "hydra.launcher.timeout_min=soon")


def test_submitit_local_sweep_lands_under_one_parent(tmp_path: Path, sqlite_uri: str):
    overrides = ["stage=baseline", "seed=0,1", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"]
    result = run_train(tmp_path, sqlite_uri, *overrides, *TINY, multirun=True)
    assert result.returncode == 0, result.stderr[-4000:]
    assert list((tmp_path / "multirun" / ".submitit").iterdir())  # the jobs went through submitit

    runs = experiment_runs(sqlite_uri, "hybrid")
    parents = [run for run in runs if run.data.tags.get("sweep") == "true"]
    children = child_runs(runs)
    assert len(parents) == 1
    assert {run.data.tags["mlflow.parentRunId"] for run in children} == {parents[0].info.run_id}
    rows = Counter((run.data.tags["row"], run.data.tags["seed"]) for run in children)
    assert rows == Counter({(row, seed): 1 for row in ("cv", "lane_follow") for seed in ("0", "1")})
    assert {run.info.status for run in children} == {"FINISHED"}
    assert parents[0].data.tags["pid"] not in {run.data.tags["pid"] for run in children}  # ran out of process


def test_ddp_dl_stage_trains_on_two_processes_and_records_one_set_of_runs(tmp_path: Path, sqlite_uri: str):
    ddp = ["trainer.strategy=ddp", "trainer.devices=2", "trainer.accelerator=cpu"]
    small = ["data.num_train=16", "data.num_val=4", "trainer.max_epochs=1", "trainer.batch_size=4"]
    result = run_train(tmp_path, sqlite_uri, "stage=dl", *TINY, *small, *ddp)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    assert "GLOBAL_RANK: 0, MEMBER: 1/2" in output and "GLOBAL_RANK: 1, MEMBER: 2/2" in output

    runs = experiment_runs(sqlite_uri, "hybrid")
    children = child_runs(runs)
    assert len(runs) - len(children) == 1  # one parent: the worker rank opened no runs of its own
    assert [run.info.status for run in children] == ["FINISHED"]
    assert {"val_minFDE", "val_minADE", "dl_train_seconds"} <= set(children[0].data.metrics)
