"""The benchmarks' smoke mode (`python -m benchmarks --quick`) runs end to end and reports every figure."""

from __future__ import annotations

import math

from benchmarks.__main__ import SCALING_FIGURE, main


def test_quick_mode_reports_every_target_and_the_scaling_curves(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'absent.db'}")  # never the repo's store
    out = tmp_path / "performance.md"
    results = main(["--quick", "--out", str(out)])

    figures = {row["figure"]: row["value"] for row in results["targets"]}
    assert len(figures) == 7 and results["pipeline"] == {
        "found": False,
        "reason": f"no MLflow store at sqlite:///{tmp_path / 'absent.db'}",
    }
    assert all(math.isfinite(value) and value > 0 for value in figures.values())
    rl = results["rl"]["ppo_batched"]
    assert 0.5 < rl["env_share"] + rl["inference_share"] + rl["update_share"] <= 1.0 + 1e-6
    for curve in ("agents", "lanes", "scenes"):
        exponents = results["scaling"][curve]["exponents"]
        assert all(math.isfinite(b) for b in exponents.values())
    report = out.read_text()
    assert "| PPO end to end vs naive 730 agent-steps/s |" in report
    assert "## Scaling" in report and f"![scaling]({SCALING_FIGURE})" in report
    assert "## `python -m hybrid.train` by stage" in report
    assert (tmp_path / SCALING_FIGURE).stat().st_size > 0
    assert not list(tmp_path.glob("*.tmp*")) and not (tmp_path / "absent.db").exists()
