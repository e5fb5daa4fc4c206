"""The report's specs (`ablations/*.yaml`) name exactly the rows their sweep (`conf/ablation/*.yaml`) produces,
and every claim compares two of those rows: a renamed or added row, or a typo in a claim, fails here rather than
as a "missing runs" stop at the end of a study. The row names come from the stage's own naming (`StageRunner`)
applied to each composed job, and every row a predict command accepts is a registered row."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from hybrid import ensemble_rows
from hybrid.config import register_configs, to_config
from hybrid.predict import PREDICTOR_ROWS
from hybrid.report import load_specs
from hybrid.stages import ROWS, StageRunner

CONF = Path(__file__).resolve().parents[1] / "conf"
register_configs()
SPECS = [spec for spec in load_specs() if not spec.get("rows_from_runs")]  # the reward grid's rows are its runs


def _compose(*overrides: str, hydra: bool = False):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)


def sweep_jobs(ablation: str) -> list[list[str]]:
    """The overrides of every job of `ablation`'s sweep: the cartesian product of its sweeper params."""
    params = OmegaConf.to_container(_compose(f"ablation={ablation}", hydra=True).hydra.sweeper.params)
    axes = [[f"{key}={value}" for value in str(values).split(",")] for key, values in params.items()]
    return [[f"ablation={ablation}", *job] for job in itertools.product(*axes)]


def produced_rows(ablation: str) -> set[str]:
    """The row names the sweep's jobs log, as StageRunner names them (without loading any data)."""
    rows = set()
    for overrides in sweep_jobs(ablation):
        runner = StageRunner.__new__(StageRunner)
        runner.cfg = to_config(_compose(*overrides))
        rows |= {runner._row_name(kind) for kind in runner.cfg.stage.rows}
    return rows


@pytest.mark.parametrize("spec", SPECS, ids=[spec["name"] for spec in SPECS])
def test_a_spec_names_the_rows_its_sweep_produces(spec):
    keys = [row["key"] for row in spec["rows"]]
    assert len(set(keys)) == len(keys)
    assert set(keys) == produced_rows(spec["experiment"])


@pytest.mark.parametrize("spec", SPECS, ids=[spec["name"] for spec in SPECS])
def test_every_claim_compares_two_rows_of_its_spec(spec):
    keys = {row["key"] for row in spec["rows"]}
    for claim in spec.get("claims", []):
        assert {claim["better"], claim["worse"]} <= keys, claim["claim"]


def test_predict_rows_are_registered_rows():
    ensemble_rows.register_rows()  # as hybrid.train does before it reads `stage.rows`: dl_ensemble is one of them
    assert set(PREDICTOR_ROWS.names()) <= set(ROWS.names())


# the fewest val scenes a claim of the committed study may rest on (the claims issue: 250 cannot resolve 2-3%)
CLAIM_SCENES = 1000


@pytest.mark.parametrize("spec", [s for s in SPECS if s.get("claims")], ids=lambda s: s["name"])
def test_every_claim_of_the_default_study_rests_on_1000_val_scenes(spec):
    """Each job of a table with claims scores its rows, and the subsets those claims read (the untrained
    initialisation, the checkpoints along training), on at least 1000 val scenes at profile=default."""
    claims = spec["claims"]
    untrained = any(claim.get("worse_split") == "val_untrained" for claim in claims)
    checkpoints = any(claim.get("kind") == "steps_to_target" for claim in claims)
    for overrides in sweep_jobs(spec["experiment"]):
        cfg = to_config(_compose(*overrides, "profile=default"))
        assert cfg.data.num_val >= CLAIM_SCENES, overrides
        if untrained:
            assert cfg.rl.untrained_eval_scenes is None or cfg.rl.untrained_eval_scenes >= CLAIM_SCENES, overrides
        if checkpoints:
            assert cfg.rl.checkpoint_eval_scenes >= CLAIM_SCENES, overrides


def test_a_row_setting_wins_over_its_table_setting():
    """Table 3 evaluates checkpoints along training; its variant rows, which no claim reads there, turn them off."""
    paper_row = to_config(_compose("ablation=rl_table", "row=transformer_kin"))
    variant = to_config(_compose("ablation=rl_table", "row=transformer_kin_agents"))
    assert paper_row.rl.checkpoint_eval_every > 0 and variant.rl.checkpoint_eval_every == 0
