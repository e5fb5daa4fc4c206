"""`dvc.yaml` runs every table of `ablations/` and depends on what a fresh clone has: a table left out of the
pipeline, or a stage keyed on a cache folder, fails here rather than as a stale or always-rerun study."""

from __future__ import annotations

import re
from pathlib import Path

import yaml
from hydra import compose, initialize_config_dir

from hybrid.config import register_configs
from hybrid.report import load_specs
from tests.test_ablation_specs import sweep_jobs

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


# the groups a table stage may depend on as whole folders: every job composes one yaml of each. Rows and
# ablations are listed file by file, so that a new table's yamls leave the other tables' stages up to date
PER_SWEEP_GROUPS = ("conf/row", "conf/ablation")


def composed_yamls(ablation: str) -> set[str]:
    """Every conf/ yaml a job of `ablation`'s sweep composes: conf/config.yaml, the chosen option of each group
    (`hydra.runtime.choices`) that is a file of conf/ (hydra/launcher=joblib is a plugin's), and the ablations the
    ablation's own defaults list pulls in (rl_table_paper_rows extends rl_table)."""
    conf = REPO / "conf"
    found, jobs = {"conf/config.yaml"}, sweep_jobs(ablation)
    with initialize_config_dir(version_base="1.3", config_dir=str(conf)):
        for job in jobs:
            choices = compose("config", overrides=job, return_hydra_config=True).hydra.runtime.choices
            for group, option in choices.items():
                if option is not None and (conf / group / f"{option}.yaml").is_file():
                    found.add(f"conf/{group}/{option}.yaml")
    pending = [ablation]
    while pending:
        path = conf / "ablation" / f"{pending.pop()}.yaml"
        found.add(f"conf/ablation/{path.name}")
        defaults = yaml.safe_load(path.read_text()).get("defaults", [])
        pending += [e for e in defaults if isinstance(e, str) and (conf / "ablation" / f"{e}.yaml").is_file()]
    return found


def test_every_yaml_a_stage_composes_is_among_its_deps_and_rows_are_listed_one_by_one() -> None:
    for name, stage in STAGES.items():
        ablations = re.findall(r"ablation=(\w+)", stage["cmd"])
        if not ablations:
            continue
        deps = paths(stage["deps"])
        assert "conf" not in deps and not set(PER_SWEEP_GROUPS) & set(deps), f"stage {name} depends on all rows"
        for ablation in ablations:
            for path in sorted(composed_yamls(ablation)):
                covered = [dep for dep in deps if path == dep or path.startswith(f"{dep}/")]
                assert covered, f"stage {name} composes {path} (ablation={ablation}) but does not depend on it"
