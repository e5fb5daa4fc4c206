"""`dvc.yaml` runs every table of `ablations/` and depends on what a fresh clone has: a table left out of the
pipeline, or a stage keyed on a cache folder, fails here rather than as a stale or always-rerun study."""

from __future__ import annotations

import re
from pathlib import Path

import yaml
from hydra import compose, initialize_config_dir

from hybrid.config import register_configs
from hybrid.report import load_specs

REPO = Path(__file__).resolve().parents[1]
register_configs()
STAGES = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]


def paths(entries: list) -> list[str]:
    """The paths of a stage's deps or outs (each a string, or a one-key mapping to its options)."""
    return [entry if isinstance(entry, str) else next(iter(entry)) for entry in entries]


def test_every_table_has_a_stage_that_writes_its_metrics_and_the_report_reads_them() -> None:
    report = STAGES["report"]
    for spec in load_specs():
        name = spec["name"]
        writers = [
            stage for stage in STAGES.values() if f"--metrics {name} --metrics-out metrics/{name}.json" in stage["cmd"]
        ]
        assert len(writers) == 1, f"ablations/ table {name!r} is written by {len(writers)} dvc stages"
        assert f"metrics/{name}.json" in paths(writers[0]["metrics"])
        assert f"metrics/{name}.json" in paths(report["deps"]), f"the report stage does not depend on table {name!r}"
    assert "--tables" not in report["cmd"], "the report stage builds every table of ablations/"


def test_no_stage_depends_on_or_writes_a_cache_folder() -> None:
    """A cache (.cache/) holds whatever configs ran on a machine, so its hash differs from one machine to the next:
    the study's stages depend on the data's identity (metrics/data.json holds its manifest hash) instead."""
    with initialize_config_dir(version_base="1.3", config_dir=str(REPO / "conf")):
        prepared = compose("config").data  # what the data stage prepares (at every profile: counts aside)
        for name, stage in STAGES.items():
            listed = paths(stage.get("deps", [])) + paths(stage.get("outs", []))
            assert not [path for path in listed if path.startswith(".cache")], f"stage {name} lists a cache folder"
            for ablation in re.findall(r"ablation=(\w+)", stage["cmd"]):
                if compose("config", overrides=[f"ablation={ablation}"]).data == prepared:
                    assert "metrics/data.json" in paths(stage["deps"]), f"stage {name} does not depend on its data"
