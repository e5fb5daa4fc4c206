"""The report rebuilds tables and claims from MLflow runs, marks missing rows, and is reproducible."""

from __future__ import annotations

from mlflow.tracking import MlflowClient

from hybrid import report
from hybrid.tracking.runs import Tracker


def _log_rl_table(uri: str) -> None:
    tracker = Tracker(uri, "rl_table", None, "rl_table-sweep", {"ablation": "rl_table"})
    means = {"vanilla": 0.9, "vanilla_kin": 0.7, "transformer": 0.8, "spline": 0.75}  # transformer_kin missing
    for seed in range(3):
        for row, mean in means.items():
            with tracker.row_run(row, seed, {"ablation": "rl_table"}, {}, "") as run:
                run.log_metrics({"val_minADE": mean + 0.01 * seed, "val_minFDE": 2 * mean})
                if row == "vanilla":
                    run.log_text("not a real recording", "rerun/rollouts.rrd")
                if row != "spline":
                    run.log_metrics({"val_untrained_minADE": 0.85 + 0.01 * seed})
                    for step in range(5):
                        reward = (0.2 if row.endswith("_kin") else 0.1) * step + 0.01 * seed
                        run.log_metrics({report.REWARD_CURVE_KEY: reward}, step=step * 100)
    tracker.close()


def test_tables_claims_and_figures_from_mlflow(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_rl_table(uri)
    out = tmp_path / "reports"
    report.generate(out, uri, "python -m hybrid.report")

    table = (out / "table3_rl.md").read_text()
    assert "0.910 ± 0.010 (n=3)" in table  # vanilla minADE, beside the paper's 0.320
    assert "| 0.320 | +0.590 |" in table
    assert "Transformer-PPO + kinematics (paper's) | missing" in table
    assert "missing" in (out / "table2_dl_heterogeneity.md").read_text()  # no dl runs at all
    assert (out / "table3_rl.tex").read_text().startswith("\\begin{table}")

    claims = (out / "claims.md").read_text()
    assert "| RL: the kinematic model improves accuracy | **inconclusive** |" in claims  # transformer_kin missing
    assert "| RL: Transformer PPO beats vanilla (MLP) PPO | **inconclusive** |" in claims
    # vanilla (0.9) trains worse than its initialisation (0.85), vanilla_kin (0.7) better, transformer_kin missing
    learning = next(line for line in claims.splitlines() if "beats its own untrained initialisation" in line)
    assert "**not replicated**" in learning and "vanilla_kin: trained 0.710±0.010 vs untrained 0.860±0.010" in learning
    # the spline logs no untrained_minADE: "—" after minFDE's paper and Δ columns, not "missing"
    spline = next(line for line in table.splitlines() if line.startswith("| Cubic spline"))
    assert "| 1.500 ± 0.000 (n=3) | — | — | — |" in spline and "missing" not in spline
    assert (out / "figures" / "rl_training_curves.png").stat().st_size > 1000
    assert (out / "figures" / "table3_rl_minADE.png").exists()
    assert "claims.md" in (out / "README.md").read_text()
    # every row names its runs, one per seed, and marks those holding a recording
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("rl_table")
    assert f"MLflow experiment `rl_table`, id {experiment.experiment_id}" in table
    for row, label in (("vanilla", "Vanilla-PPO: "), ("spline", "Cubic spline")):
        line = next(line for line in table.splitlines() if line.startswith(f"- {label}"))
        ids = [r.info.run_id for r in client.search_runs([experiment.experiment_id], f"tags.row = '{row}'")]
        assert len(ids) == 3 and all(f"`{run_id}`" in line for run_id in ids)
        assert line.count(" rrd") == (3 if row == "vanilla" else 0)
    assert not list(out.rglob("*.tmp*"))


def test_compare_rule():
    table = report.TableData({"columns": ["minADE"]})
    table.cells = {
        "a": {"minADE": report.Cell([1.0, 1.1])},
        "b": {"minADE": report.Cell([2.0, 2.1])},
        "c": {"minADE": report.Cell([1.05])},
    }
    assert report.compare(table, "a", "b", "minADE")[0] == "replicated"
    assert report.compare(table, "b", "a", "minADE")[0] == "not replicated"
    assert report.compare(table, "a", "c", "minADE")[0] == "inconclusive"  # one seed


def test_report_is_reproducible(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_rl_table(uri)
    first, second = tmp_path / "a", tmp_path / "b"
    report.generate(first, uri, "cmd")
    report.generate(second, uri, "cmd")
    for path in first.rglob("*"):
        if path.is_file():
            assert path.read_bytes() == (second / path.relative_to(first)).read_bytes(), path.name


def test_metrics_json(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_rl_table(uri)
    report.write_metrics("rl_table", tmp_path / "m.json", uri)
    text = (tmp_path / "m.json").read_text()
    assert '"vanilla.minADE.n": 3' in text
    assert MlflowClient(uri).get_experiment_by_name("rl_table") is not None
