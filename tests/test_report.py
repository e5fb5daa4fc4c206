"""The report: paired-bootstrap verdicts from per-scene tables, tables that compare like with like, and
a rebuild from results/ that gives the same bytes as the rebuild from the MLflow store."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from hybrid import report
from hybrid.tracking import results as compact
from hybrid.tracking.committed import ReusingTracker
from hybrid.tracking.results import HASH_COLUMNS
from hybrid.tracking.runs import Tracker

NUM_SCENES = 40
JSON_KEYS = {"claim", "verdict", "metric", "effect", "ci_low", "ci_high", "n_seeds", "n_scenes"}


def scene_table(mean_ade: float, seed: int, row_noise: int, num_scenes: int = NUM_SCENES) -> pd.DataFrame:
    """A per-scene table as `evaluate_scenes` writes it: scene difficulty shared by every row and seed."""
    difficulty = np.random.default_rng(123).gamma(2.0, 0.5, num_scenes)
    noise = np.random.default_rng(1000 * seed + row_noise).normal(0, 0.05, num_scenes)
    ade = mean_ade * difficulty + noise
    return pd.DataFrame(
        {
            "scene_id": [f"s{i:03d}" for i in range(num_scenes)],
            "agent_id": "focal",
            "minADE": ade,
            "minFDE": 2 * ade,
            "miss": (2 * ade > 2.0).astype(float),
            "brier_minFDE": 2 * ade + 0.5,
            "DAC": np.where(np.arange(num_scenes) % 4 == 0, 0.5, 1.0),
            "n_DAC": 1.0,
            "collision_rate": np.where(np.arange(num_scenes) % 3 == 0, 1 / 3, 0.0),
            "n_collision_rate": 3.0,
        }
    )


def log_row(tracker: Tracker, tmp: Path, row: str, seed: int, mean: float, tags: dict, extra=None) -> str:
    with tracker.row_run(row, seed, tags, {}, "") as run:
        table = scene_table(mean, seed, sum(map(ord, row)))
        run.log_metrics({f"val_{k}": v for k, v in table_means(table).items()})
        path = tmp / f"{run.run_id}" / "val.parquet"
        path.parent.mkdir(parents=True)
        table.to_parquet(path, index=False)
        run.log_artifact(path, "per_scene")
        if extra:
            extra(run, tmp, seed)
        return run.run_id


def table_means(table: pd.DataFrame) -> dict[str, float]:
    from hybrid.eval.evaluate import table_means as means

    return means(table)


def rl_extras(row: str, mean: float):
    def extra(run, tmp: Path, seed: int) -> None:
        untrained = scene_table(mean * 1.5, seed, 7)
        path = tmp / run.run_id / "val_untrained.parquet"
        untrained.to_parquet(path, index=False)
        run.log_artifact(path, "per_scene")
        run.log_metrics({"val_untrained_minADE": table_means(untrained)["minADE"]})
        for step in range(1, 6):  # the kinematic rows learn twice as fast
            rate = 2.0 if row.endswith("_kin") else 1.0
            run.log_metrics({compact.CHECKPOINT_KEY: mean + 2.0 / (1 + rate * step) + 0.01 * seed}, step=step * 1000)
            run.log_metrics({compact.REWARD_CURVE_KEY: rate * step}, step=step * 1000)

    return extra


RL_MEANS = {
    "vanilla": 1.2,
    "vanilla_kin": 1.0,
    "transformer": 1.1,
    "transformer_kin": 0.8,
    "transformer_kin_agents": 0.85,
    "vanilla_kin_residual": 0.52,
    "transformer_kin_residual": 0.48,
    "vanilla_kin_dagger": 0.55,
    "transformer_kin_dagger": 0.53,
    "spline": 0.81,
    "tracker": 0.5,
}
MAIN_MEANS = {
    "cv": 2.0,
    "lane_follow": 1.9,
    "dl": 1.0,
    "dl_spline": 1.1,
    "dl_nocalib_spline": 1.15,
    "dl_tracker": 1.05,
    "hybrid": 0.99,
    "hybrid_residual": 0.8,
}


def row_key(table: str, row: str, seed: int) -> str:
    """A made-up row key (the config hash `hybrid.stages` tags a run with)."""
    return f"{table}.{row}.{seed}"


def fabricate_store(uri: str, tmp: Path, seeds=(0, 1)) -> None:
    """A tiny, made-up study: Table 3 and Table 1, two seeds, per-scene tables, checkpoint curves."""
    for name, means in (("rl_table", RL_MEANS), ("main_table", MAIN_MEANS)):
        tracker = Tracker(uri, name, None, f"{name}-sweep", {"ablation": name})
        tags = {"ablation": name, "profile": "smoke", "data": "synthetic"}
        for seed in seeds:
            for row, mean in means.items():
                rl = name == "rl_table" and row not in ("spline", "tracker")
                keyed = {**tags, "config_hash": row_key(name, row, seed)}
                run_id = log_row(tracker, tmp, row, seed, mean, keyed, rl_extras(row, mean) if rl else None)
                if row == "hybrid" and seed == 0:
                    tracker.client.log_text(run_id, "not a real png", compact.PANEL_ARTIFACT)
                if row == "vanilla":
                    tracker.client.log_text(run_id, "not a real recording", "rerun/rollouts.rrd")
        tracker.close()


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study")
    with pytest.MonkeyPatch.context() as patch:  # what a run records of the machine is not what this test is about
        patch.setattr("hybrid.tracking.runs.pip_freeze", lambda: "")
        patch.setattr("hybrid.tracking.runs.hardware", lambda: {})
        fabricate_store(f"sqlite:///{root / 'mlflow.db'}", root / "artifacts")
    generate(root, "reports_store", "results")
    return root


def generate(root: Path, out: str, results: str, uri: str | None = None) -> list[Path]:
    uri = uri or f"sqlite:///{root / 'mlflow.db'}"
    return report.generate(root / out, uri, "cmd", None, root / results, only=["rl_table", "main_table"])


def test_report_from_the_store_then_from_results_alone_gives_the_same_bytes(study, tmp_path):
    files = sorted(p.name for p in (study / "results").iterdir())
    assert files == sorted([*(f"{n}.parquet" for n in compact.RESULT_FILES), compact.PANEL_FILE])
    # a fresh clone: results/ and no store
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copytree(study / "results", clone / "results")
    generate(clone, "reports", "results")
    first = {p.relative_to(study / "reports_store"): p.read_bytes() for p in (study / "reports_store").rglob("*.*")}
    second = {p.relative_to(clone / "reports"): p.read_bytes() for p in (clone / "reports").rglob("*.*")}
    assert first.keys() == second.keys()
    for name, data in first.items():
        assert data == second[name], name
    assert (clone / "reports" / "figures" / compact.PANEL_FILE).read_bytes() == b"not a real png"
    assert not list((clone / "reports").rglob("*.tmp*"))


def test_committed_runs_copied_into_an_empty_store_report_the_same_bytes(study, tmp_path):
    """A fresh clone's sweep finds each row's key among the committed runs and copies the run, with its curves,
    per-scene tables and panel, so a report from the new store rebuilds results/ byte for byte."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    committed = compact.read_results(study / "results")
    for table in ("rl_table", "main_table"):
        tracker = ReusingTracker(
            uri, table, None, f"{table}-sweep", {"ablation": table}, table=table, results_dir=study / "results"
        )
        for row, seed in committed.runs[committed.runs["table"] == table][["row", "seed"]].itertuples(index=False):
            metrics = tracker.finished_row(row, "config_hash", row_key(table, row, int(seed)))
            assert metrics is not None and "val_minADE" in metrics, (table, row, seed)
        assert tracker.finished_row("hybrid", "config_hash", "another key") is None  # a changed row is computed
        tracker.close()
    client = MlflowClient(uri)
    copies = client.search_runs([client.get_experiment_by_name("rl_table").experiment_id], "tags.row = 'vanilla'")
    assert {run.data.tags["committed.run_id"] for run in copies} <= set(committed.runs["run_id"])
    rebuilt = tmp_path / "clone"
    rebuilt.mkdir()
    report.generate(rebuilt / "reports", uri, "cmd", None, rebuilt / "results", only=["rl_table", "main_table"])
    for name in [*(f"{n}.parquet" for n in compact.RESULT_FILES), compact.PANEL_FILE]:
        assert (rebuilt / "results" / name).read_bytes() == (study / "results" / name).read_bytes(), name
    # the copy of a copy is the committed run again: the store now holds every row, so nothing is copied twice
    again = ReusingTracker(uri, "rl_table", None, "again", {}, table="rl_table", results_dir=study / "results")
    assert again.finished_row("vanilla", "config_hash", row_key("rl_table", "vanilla", 0)) is not None
    assert len(client.search_runs([again.experiment_id], "tags.row = 'vanilla'")) == len(copies)
    # a sweep that looks only among its own jobs' runs (skip_finished=false) computes its reference rows itself
    assert again.finished_row("spline", "config_hash", row_key("rl_table", "spline", 0), this_parent_only=True) is None


def test_a_copy_cut_short_ends_failed_and_is_not_a_finished_row(study, tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = ReusingTracker(uri, "rl_table", None, "sweep", {}, table="rl_table", results_dir=study / "results")

    def cut_short(*args):
        raise OSError("disk full")

    monkeypatch.setattr(tracker, "_log_committed", cut_short)
    with pytest.raises(OSError, match="disk full"):
        tracker.finished_row("vanilla", "config_hash", row_key("rl_table", "vanilla", 0))
    runs = tracker.client.search_runs([tracker.experiment_id], "tags.row = 'vanilla'")
    assert [run.info.status for run in runs] == ["FAILED"]
    assert Tracker.finished_row(tracker, "vanilla", "config_hash", row_key("rl_table", "vanilla", 0)) is None


def test_results_written_before_runs_carried_their_key_are_never_reused(study, tmp_path):
    old = tmp_path / "results"
    shutil.copytree(study / "results", old)
    runs = pd.read_parquet(old / "runs.parquet").drop(columns=list(HASH_COLUMNS))
    runs.to_parquet(old / "runs.parquet", index=False)
    assert (compact.read_results(old).runs["config_hash"] == "").all()
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = ReusingTracker(uri, "rl_table", None, "sweep", {}, table="rl_table", results_dir=old)
    assert tracker.finished_row("vanilla", "config_hash", row_key("rl_table", "vanilla", 0)) is None
    assert tracker.finished_row("vanilla", "config_hash", "") is None


def test_tables_label_the_papers_dataset_and_compute_no_delta_across_datasets(study):
    table = (study / "reports_store" / "table3_rl.md").read_text()
    assert "minADE (paper, AV1 val)" in table and "Δ" not in table.split("## val")[1].split("Cells are")[0]
    assert "Our runs are on data `synthetic`; the paper's values are on AV1 val" in table
    vanilla = next(line for line in table.splitlines() if line.startswith("| Vanilla-PPO |"))
    assert "| 0.320 |" in vanilla and "(n=2)" in vanilla
    spline = next(line for line in table.splitlines() if line.startswith("| Cubic spline"))
    assert "missing" not in spline and "| — |" in spline  # the spline logs no untrained_minADE
    assert "## test" not in table  # no run logs test_ metrics
    assert "(paper, AV1 test)" in (study / "reports_store" / "table1_main.md").read_text()
    experiment = MlflowClient(f"sqlite:///{study / 'mlflow.db'}").get_experiment_by_name("rl_table")
    assert f"MLflow experiment `rl_table`, id {experiment.experiment_id}" in table
    line = next(line for line in table.splitlines() if line.startswith("- Vanilla-PPO: "))
    assert line.count(" rrd") == 2


def test_claims_json_has_every_claim_with_its_interval(study):
    entries = json.loads((study / "reports_store" / "claims.json").read_text())
    assert all(set(e) >= JSON_KEYS for e in entries)
    by_claim = {e["claim"]: e for e in entries}
    # the specs have the tracker and dl_tracker rows: their claims are listed (Table 3's, the paper's hybrid's and
    # the residual hybrid's), and so are the three of the rows trained by DAgger on the tracker
    assert sum("tracker" in claim for claim in by_claim) == 6
    dagger = by_claim[
        "RL (our check): trained by DAgger on the tracker instead of by PPO, the paper's Transformer policy + "
        "kinematics is more accurate"
    ]
    assert dagger["verdict"] == "replicated"  # fabricated means 0.53 vs 0.8
    specs = {spec["name"]: spec for spec in report.load_specs()}  # every claim of both specs has its rows here
    assert len(entries) == sum(len(specs[name]["claims"]) for name in ("rl_table", "main_table"))
    residual = by_claim["Hybrid, residual variant (our check): the residual action improves on the paper's hybrid"]
    assert residual["verdict"] == "replicated" and residual["n_seeds"] == 2  # fabricated means 0.8 vs 0.99
    kin = by_claim["RL: the kinematic model improves accuracy (Transformer PPO)"]
    assert kin["verdict"] == "replicated" and kin["n_seeds"] == 2 and kin["n_scenes"] == NUM_SCENES
    assert kin["ci_low"] <= kin["effect"] <= kin["ci_high"]
    expected = table_means(scene_table(0.3, 0, 0))["minADE"]  # (1.1 − 0.8) × the scenes' mean difficulty
    assert kin["effect"] == pytest.approx(expected, abs=0.03)
    assert by_claim["RL (our check): vanilla PPO beats its own untrained initialisation"]["verdict"] == "replicated"
    speed = by_claim["RL: the kinematic model speeds up training (vanilla PPO)"]
    assert speed["metric"] == compact.CHECKPOINT_KEY and speed["effect"] > 0 and speed["n_scenes"] is None
    assert by_claim["DL (our check): the DL stage beats constant velocity"]["verdict"] == "replicated"
    claims = (study / "reports_store" / "claims.md").read_text()
    assert "| claim | verdict | metric | effect [95% CI] | MDE (80% power) |" in claims
    assert (study / "reports_store" / "figures" / "rl_steps_to_target.png").stat().st_size > 1000


def test_no_run_in_either_source_stops_naming_the_absent_rows(tmp_path):
    with pytest.raises(report.MissingRuns, match=r"rl_table/vanilla, rl_table/vanilla_kin"):
        report.generate(tmp_path / "r", f"sqlite:///{tmp_path / 'm.db'}", "cmd", None, tmp_path / "res", ["rl_table"])
    assert not (tmp_path / "res").exists() and not (tmp_path / "m.db").exists()  # nor a new empty store


# ---- verdicts from synthetic per-scene tables (no store) ------------------------------------
def synthetic_table(arms: dict[str, list[pd.DataFrame]], spec_rows: list[str]) -> report.TableData:
    runs, scenes = [], []
    for row, tables in arms.items():
        for seed, table in enumerate(tables):
            run_id = f"{row}-{seed}"
            runs.append({"table": "t", "row": row, "seed": str(seed), "run_id": run_id, "profile": "p"})
            ids = pd.DataFrame({"run_id": run_id, "split": "val"}, index=table.index)
            scenes.append(pd.concat([ids, table], axis=1))
    results = compact.Results.empty()
    results.runs = pd.DataFrame(runs)
    results.per_scene = pd.concat(scenes, ignore_index=True)
    spec = {"name": "t", "columns": ["minADE"], "rows": [{"key": r, "label": r} for r in spec_rows]}
    return report.TableData(spec, results)


def per_scene(values: np.ndarray, column: str) -> pd.DataFrame:
    frame = pd.DataFrame({"scene_id": [f"s{i}" for i in range(values.size)], "agent_id": "a"})
    if column in ("DAC", "collision_rate"):  # scene-level: a rate with its count
        frame[column], frame[f"n_{column}"] = values, 2.0
    else:
        frame[column] = values
    return frame


@pytest.mark.parametrize("metric", ["minADE", "DAC"])
@pytest.mark.parametrize("shift, expected", [(0.2, "replicated"), (-0.2, "contradicted"), (0.0, "inconclusive")])
def test_every_verdict_path_for_lower_and_higher_is_better(metric, shift, expected):
    """`shift` moves `a` in the paper's direction (lower minADE, higher DAC) relative to `b`."""
    rng = np.random.default_rng(5)
    base = rng.uniform(0.3, 0.7, (3, 200))
    direction = 1.0 if metric in report.HIGHER_IS_BETTER else -1.0
    a = [per_scene(base[s] + direction * shift + rng.normal(0, 0.02, 200), metric) for s in range(3)]
    b = [per_scene(base[s] + rng.normal(0, 0.02, 200), metric) for s in range(3)]
    table = synthetic_table({"a": a, "b": b}, ["a", "b"])
    verdict = report.paired_claim(table, {"claim": "a beats b", "better": "a", "worse": "b", "metric": metric})
    assert verdict.verdict == expected
    assert (verdict.n_seeds, verdict.n_scenes) == (3, 200)
    assert verdict.effect == pytest.approx(shift, abs=0.01)
    assert verdict.ci_low <= verdict.effect <= verdict.ci_high and verdict.mde > 0


def test_the_bootstrap_interval_covers_a_known_effect_about_95_percent_of_the_time():
    """Scores with a seed effect, a scene effect shared by both rows and all seeds, and noise: the interval
    of the paired bootstrap must hold the true difference of the population means in about 95% of designs."""
    rng = np.random.default_rng(0)
    true_effect, seeds, scenes, covered = 0.1, 3, 150, 0
    repetitions = 200
    for rep in range(repetitions):
        scene = rng.normal(0, 0.5, scenes)
        worse = 1.0 + scene + rng.normal(0, 0.02, (seeds, 1)) + rng.normal(0, 0.2, (seeds, scenes))
        better = 1.0 - true_effect + scene + rng.normal(0, 0.02, (seeds, 1)) + rng.normal(0, 0.2, (seeds, scenes))
        ones = np.ones((seeds, scenes))
        effect = report.paired_bootstrap((better, ones), (worse, ones), -1.0, replicates=400, seed=rep)
        covered += effect.ci_low <= true_effect <= effect.ci_high
    assert 0.9 <= covered / repetitions <= 0.99


def test_a_zero_effect_is_inconclusive():
    rng = np.random.default_rng(1)
    scene = rng.normal(0, 0.5, 300)
    a, b = (1.0 + scene + rng.normal(0, 0.2, (2, 300)) for _ in range(2))
    ones = np.ones((2, 300))
    assert report.paired_bootstrap((a, ones), (b, ones), -1.0).verdict == "inconclusive"


def test_runs_without_per_scene_tables_are_inconclusive_with_the_reason():
    table = synthetic_table({"a": [per_scene(np.ones(5), "minADE")]}, ["a", "b"])
    table.results.runs = pd.concat([table.results.runs, pd.DataFrame([{"row": "b", "seed": "0", "run_id": "old"}])])
    verdict = report.paired_claim(table, {"claim": "c", "better": "a", "worse": "b", "metric": "minADE"})
    assert verdict.verdict == "inconclusive" and "no per-scene results logged for b" in verdict.reason


def test_claims_are_listed_only_when_the_spec_has_their_rows():
    claim = {"claim": "c", "better": "a", "worse": "tracker", "metric": "minADE"}
    table = synthetic_table({"a": [per_scene(np.ones(5), "minADE")]}, ["a"])
    table.spec["claims"] = [claim]
    assert report.claims({"t": table}) == []
    table.spec["rows"].append({"key": "tracker", "label": "tracker"})
    assert [v.claim for v in report.claims({"t": table})] == ["c"]


def test_training_speed_without_checkpoint_evaluations_is_inconclusive():
    table = synthetic_table({"a": [per_scene(np.ones(5), "minADE")], "b": [per_scene(np.ones(5), "minADE")]}, ["a"])
    claim = {"claim": "c", "kind": "steps_to_target", "better": "a", "worse": "b", "metric": compact.CHECKPOINT_KEY}
    verdict = report.training_speed_claim(table, claim)
    assert verdict.verdict == "inconclusive" and verdict.reason == "no checkpoint evaluations logged"


# ---- collect -------------------------------------------------------------------------------
def test_collect_takes_the_newest_finished_run_per_row_and_seed_within_one_profile(tmp_path, monkeypatch):
    monkeypatch.setattr("hybrid.tracking.runs.pip_freeze", lambda: "")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = Tracker(uri, "rl_table", None, "rl_table-sweep", {"ablation": "rl_table"})
    ids = {}
    for name, profile, value in (("old", "default", 1.0), ("new", "default", 2.0), ("smoke", "smoke", 3.0)):
        time.sleep(0.01)
        with tracker.row_run("vanilla", 0, {"ablation": "rl_table", "profile": profile}, {}, "") as run:
            run.log_metrics({"val_minADE": value})
            ids[name] = run.run_id
    tags = {"ablation": "rl_table", "profile": "default"}
    with pytest.raises(RuntimeError), tracker.row_run("vanilla", 0, tags, {}, "") as run:
        run.log_metrics({"val_minADE": 9.0})  # the newest default run fails: it must not count
        raise RuntimeError("killed")
    tracker.close()
    spec = next(s for s in report.load_specs() if s["name"] == "rl_table")
    client = MlflowClient(uri)
    default = report.collect(client, spec, "default")
    assert default.runs["run_id"].tolist() == [ids["new"]]
    assert report.TableData(spec, default).cell("vanilla", "val_minADE").values == [2.0]
    assert report.collect(client, spec, None).runs["run_id"].tolist() == [ids["smoke"]]  # the newest profile


def test_metrics_json(study, tmp_path):
    report.write_metrics("rl_table", tmp_path / "m.json", f"sqlite:///{study / 'mlflow.db'}")
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["vanilla.minADE.n"] == 2 and "spline.minADE.mean" in metrics


def test_a_delta_only_on_the_papers_dataset_and_split_and_a_test_block_when_test_metrics_exist():
    spec = {
        "name": "t",
        "title": "T",
        "command": "cmd",
        "experiment": "t",
        "columns": ["minADE"],
        "paper_source": {"data": "av1", "split": "test", "label": "AV1 test"},
        "rows": [{"key": "a", "label": "A", "paper": {"minADE": 0.8}}],
    }
    results = compact.Results.empty()
    metrics = [
        {"run_id": "r0", "key": "val_minADE", "value": 1.0},
        {"run_id": "r0", "key": "test_minADE", "value": 1.1},
    ]
    results.metrics = pd.DataFrame(metrics)
    for data, has_delta in (("synthetic", False), ("av1", True)):
        results.runs = pd.DataFrame(
            [{"row": "a", "seed": "0", "run_id": "r0", "data": data, "experiment_id": "1", "recording": False}]
        )
        text = report.markdown_table(report.TableData(spec, results))
        val, test = text.split("## val")[1].split("## test")
        assert "minADE (paper, AV1 test)" in val and "Δ" not in val  # val against the paper's test: never a Δ
        assert ("| +0.300 |" in test) == has_delta and ("Δ" in test.split("Cells are")[0]) == has_delta
        assert ("no difference (Δ) is computed" in text) != has_delta


def test_claim_cells_keep_two_significant_digits_of_small_rates():
    """A collision-rate claim (effects near 0.0003) prints its digits instead of +0.000 [-0.000, +0.000]."""
    assert report.decimals(0.8, -0.2) == 3 and report.decimals(None, float("nan")) == 3
    assert report.decimals(0.00023, -0.00042, 0.00032) == 5 and report.decimals(0.0023) == 4
    assert report.fmt(-0.00023, report.decimals(-0.00023, -0.00042)) == "-0.00023"
