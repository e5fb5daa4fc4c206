"""The product's face, end to end: `python -m hybrid.train ...` as a user types it, read back from MLflow."""

from __future__ import annotations

import math
import re
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import rerun as rr
from mlflow.tracking import MlflowClient

from benchmarks.bench_av2 import replicate_scenarios
from hybrid.eval.evaluate import table_means
from tests.cli import run_train

VAL_KEYS = {"val_minADE", "val_minFDE", "val_MR", "val_brier_minFDE", "val_collision_rate", "val_feasible_rate"}
SMALL = ["profile=smoke", "data.num_train=60", "data.num_val=20", "data.num_test=5"]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """One working directory (store, caches, stage outputs) for the module, so data is generated once."""
    return tmp_path_factory.mktemp("cli")


def train(workspace: Path, *overrides: str, multirun: bool = False, timeout: int = 400) -> subprocess.CompletedProcess:
    tracking_uri = f"sqlite:///{workspace / 'mlflow.db'}"
    result = run_train(workspace, tracking_uri, *overrides, multirun=multirun, timeout=timeout)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-6000:]
    return result


def runs(workspace: Path, experiment: str, **tags: str):
    client = MlflowClient(f"sqlite:///{workspace / 'mlflow.db'}")
    found = client.get_experiment_by_name(experiment)
    assert found is not None, f"experiment {experiment} missing"
    filters = " and ".join(f"tags.{k} = '{v}'" for k, v in tags.items()) or None
    found_runs = client.search_runs([found.experiment_id], filter_string=filters, max_results=1000)
    return client, [r for r in found_runs if "row" in r.data.tags]  # row runs only, not the sweep's parent


def skipped_rows(result: subprocess.CompletedProcess) -> list[str]:
    """The row of every "skipping" line of a command's console, once per line."""
    marker = re.compile(r"row (\S+): a finished run with the same config exists; skipping")
    return [m.group(1) for m in marker.finditer(result.stdout + result.stderr)]


def test_baseline_on_synthetic_logs_both_rows_under_one_parent(workspace):
    result = train(workspace, "stage=baseline", *SMALL)
    assert "lane_follow" in result.stdout
    client, found = runs(workspace, "hybrid", stage="baseline")
    rows = {r.data.tags["row"]: r for r in found}
    assert set(rows) == {"cv", "lane_follow"}
    assert len({r.data.tags["mlflow.parentRunId"] for r in found}) == 1
    for run in rows.values():
        assert VAL_KEYS | {"val_DAC"} <= set(run.data.metrics)
        assert run.data.metrics["val_DAC"] < 1.0
        artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert {"config.yaml", "pip_freeze.txt", "dataset_card", "per_scene"} <= artifacts
        # the per-scene table: one row per val scene (one focal agent each), whose means are the logged metrics
        table = pd.read_parquet(client.download_artifacts(run.info.run_id, "per_scene/val.parquet", str(workspace)))
        assert table["scene_id"].nunique() == len(table) == 20
        for name, value in table_means(table).items():
            assert run.data.metrics[f"val_{name}"] == pytest.approx(value, abs=1e-6), name


def test_baseline_on_map_free_argoverse1_has_no_dac(workspace, shared_data):
    root = shared_data / "av1" / "real_dev"
    train(
        workspace,
        "stage=baseline",
        "profile=smoke",
        "data=av1",
        f"data.root={root}",
        "data.num_val=91",
        "data.num_train=400",
        "tracking.experiment=av1",
    )
    _, found = runs(workspace, "av1")
    assert {r.data.tags["row"] for r in found} == {"cv", "lane_follow"}
    for run in found:
        assert set(run.data.metrics) >= VAL_KEYS and "val_DAC" not in run.data.metrics


def test_baseline_on_argoverse2_fixture_has_every_metric(workspace, shared_data):
    root = shared_data / "av2" / "forecasting"
    train(workspace, "stage=baseline", "profile=smoke", "data=av2", f"data.root={root}", "tracking.experiment=av2")
    _, found = runs(workspace, "av2")
    assert len(found) == 2
    for run in found:
        assert VAL_KEYS | {"val_DAC"} <= set(run.data.metrics)


def test_dl_stage_trains_on_replicated_argoverse2(workspace, shared_data, tmp_path):
    root = tmp_path / "av2"
    replicate_scenarios(shared_data / "av2" / "forecasting", root, 10)
    data = ["data=av2", f"data.root={root}", "data.num_train=8", "data.num_val=2", "data.num_test=0"]
    train(workspace, "stage=dl", "profile=smoke", *data, "trainer.max_epochs=1", "tracking.experiment=av2_dl")
    _, found = runs(workspace, "av2_dl")
    assert [r.data.tags["stage"] for r in found] == ["dl"]
    metrics = found[0].data.metrics
    assert VAL_KEYS | {"val_DAC", "dl_train_seconds"} <= set(metrics) and math.isfinite(metrics["val_minFDE"])


def test_rl_table_sweep_logs_every_row_once_and_a_readable_recording(workspace):
    # the DAgger rows clone on PPO's budget: 2 episodes of the smoke profile's 16 slots, then 1 a round
    sweep = ("ablation=rl_table", "seed=0", *SMALL, "rl.total_timesteps=1024", "rl.untrained_eval_scenes=6")
    result = train(workspace, *sweep, multirun=True, timeout=900)
    client, found = runs(workspace, "rl_table", ablation="rl_table")
    names = sorted(r.info.run_name for r in found)
    # the spline and tracker references read no policy: one run of each serves the sweep's nine jobs
    rows = (
        "vanilla",
        "vanilla_kin",
        "transformer",
        "transformer_kin",
        "transformer_kin_agents",
        "vanilla_kin_residual",
        "transformer_kin_residual",
        "vanilla_kin_dagger",
        "transformer_kin_dagger",
        "spline",
        "tracker",
    )
    assert names == sorted(f"{row}/seed0" for row in rows)
    parents = {r.data.tags["mlflow.parentRunId"] for r in found}
    assert len(parents) == 1  # every child under the sweep's one parent
    (parent,) = parents
    assert client.get_run(parent).info.run_name == "rl_table-sweep"
    assert "aggregate.md" in {a.path for a in client.list_artifacts(parent)}
    assert f"parent run: {parent}" in result.stdout and "| transformer_kin | 1 |" in result.stdout
    for run in found:
        (dataset,) = run.inputs.dataset_inputs
        assert dataset.dataset.digest == run.data.tags["data_manifest"][:36]
    paper_row = next(r for r in found if r.data.tags["row"] == "transformer_kin")
    assert VAL_KEYS | {"val_goal_reach_rate", "val_untrained_minADE", "rl/episode_reward"} <= set(
        paper_row.data.metrics
    )
    per_scene = {a.path for a in client.list_artifacts(paper_row.info.run_id, "per_scene")}
    assert per_scene == {"per_scene/val.parquet", "per_scene/val_untrained.parquet"}
    scored = {  # the untrained policy on the first rl.untrained_eval_scenes val scenes, the trained one on all 20
        name: pd.read_parquet(client.download_artifacts(paper_row.info.run_id, f"per_scene/{name}.parquet"))
        for name in ("val", "val_untrained")
    }
    assert scored["val"]["scene_id"].nunique() == 20
    untrained = set(scored["val_untrained"]["scene_id"])
    assert len(untrained) == 6 and untrained < set(scored["val"]["scene_id"])
    local = client.download_artifacts(paper_row.info.run_id, "rerun/rollouts.rrd", str(workspace))
    entities = {str(chunk.entity_path) for chunk in rr.chunk.RrdReader(local).stream()}
    assert any(e.endswith("/rl/agents") for e in entities) and any(e.endswith("/map/centerlines") for e in entities)
    # within the sweep, each reference ran once and the six later jobs skipped it
    policies, references = rows[:-2], ("spline", "tracker")
    assert sorted(skipped_rows(result)) == sorted(references * (len(policies) - 1))

    # rerunning the finished sweep skips each of its 7 jobs' 3 rows and logs no new row run
    again = train(workspace, *sweep, multirun=True, timeout=900)
    assert sorted(skipped_rows(again)) == sorted([*policies, *references * len(policies)])
    _, after = runs(workspace, "rl_table", ablation="rl_table")
    assert sorted(r.info.run_id for r in after) == sorted(r.info.run_id for r in found)


def test_dl_table_sweep_logs_four_variants(workspace):
    train(workspace, "ablation=dl_table", "seed=0", *SMALL, "trainer.max_epochs=1", multirun=True, timeout=900)
    client, found = runs(workspace, "dl_table", ablation="dl_table")
    rows = {r.data.tags["row"]: r for r in found}
    assert set(rows) == {"none", "type_attr", "dir_attr_type_stack", "type_attr_dir_stack"}
    for run in rows.values():
        assert {"val_minADE", "val_minFDE", "val_MR", "val_DAC", "calibration_rectified_fraction"} <= set(
            run.data.metrics
        )
    artifacts = {a.path for a in client.list_artifacts(rows["type_attr_dir_stack"].info.run_id, "key_positions")}
    assert {p.rsplit("_", 1)[-1] for p in artifacts} == {"val.npz", "test.npz"}


def test_default_command_runs_the_hybrid_stage_with_a_recording(workspace):
    result = train(workspace, *SMALL, "trainer.max_epochs=1", "rl.total_timesteps=1024")
    assert "hybrid" in result.stdout
    client, found = runs(workspace, "hybrid", stage="hybrid")
    rows = {r.data.tags["row"]: r for r in found}
    assert set(rows) == {"cv", "lane_follow", "dl", "dl_spline", "dl_nocalib_spline", "dl_tracker", "hybrid"}
    hybrid = rows["hybrid"]
    assert VAL_KEYS | {"val_DAC", "val_goal_reach_rate", "val_mode_entropy"} <= set(hybrid.data.metrics)
    for row in rows:  # every row is scored on test too (the DL checkpoint is chosen on val)
        assert {"test_minADE", "test_minFDE", "test_brier_minFDE", "test_mode_entropy"} <= set(rows[row].data.metrics)
    assert "test_goal_reach_rate" in rows["dl_tracker"].data.metrics
    local = client.download_artifacts(hybrid.info.run_id, "rerun/rollouts.rrd", str(workspace / "hybrid"))
    entities = {str(chunk.entity_path) for chunk in rr.chunk.RrdReader(local).stream()}
    for suffix in ("/dl/modes", "/key_positions/raw", "/key_positions/calibrated", "/subscenes", "/rl/agents"):
        assert any(e.endswith(suffix) for e in entities), suffix
    assert "figures/fig4_dl_vs_hybrid.png" in {a.path for a in client.list_artifacts(hybrid.info.run_id, "figures")}
    console = result.stdout + result.stderr  # each line once, no adverts, then where to look
    assert "litlogger" not in console and "LeafSpec" not in console
    # the DL stage may come from an earlier test of this workspace; either way no line is printed twice
    assert console.count("Seed set to 0") <= 1 and console.count("DL stage: reusing") <= 1
    assert f"parent run: {hybrid.data.tags['mlflow.parentRunId']}" in result.stdout
    assert f"-r {hybrid.info.run_id} -a rerun/rollouts.rrd" in result.stdout


def test_main_table_sweep_runs_the_paper_job_and_the_residual_hybrid(workspace):
    """ablation=main_table: every row with the paper's settings (row=main) and the hybrid on the residual policy
    (row=hybrid_residual), each seed's rows under the sweep's one parent."""
    overrides = ("ablation=main_table", "seed=0", *SMALL, "trainer.max_epochs=1", "rl.total_timesteps=1024")
    train(workspace, *overrides, multirun=True, timeout=900)
    _, found = runs(workspace, "main_table", ablation="main_table")
    rows = ("cv", "lane_follow", "dl", "dl_spline", "dl_nocalib_spline", "dl_tracker", "hybrid", "hybrid_residual")
    assert sorted(r.info.run_name for r in found) == sorted(f"{row}/seed0" for row in rows)
    assert len({r.data.tags["mlflow.parentRunId"] for r in found}) == 1
    by_row = {r.data.tags["row"]: r for r in found}
    for row in ("hybrid", "hybrid_residual"):
        assert VAL_KEYS | {"test_minADE", "val_goal_reach_rate", "val_subscene_pairs_together"} <= set(
            by_row[row].data.metrics
        )
    assert by_row["hybrid"].data.tags["config_hash"] != by_row["hybrid_residual"].data.tags["config_hash"]
