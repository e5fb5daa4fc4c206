from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from hybrid import ensemble_rows
from hybrid.core.hashing import import_closure, project_imports
from hybrid.stages import ROW_MODULES, SCORING_MODULES
from tests.cli import child_runs, experiment_runs, run_in_process

ENSEMBLE = ("hybrid.ensemble_rows", "hybrid.dl.ensemble")


def test_the_ensemble_row_keys_only_its_own_runs():
    ensemble_rows.register_rows()
    for kind, modules in ROW_MODULES.items():
        closure = set(import_closure(*SCORING_MODULES, *modules))
        if kind == ensemble_rows.ROW:
            assert set(ENSEMBLE) <= closure
        else:  # an edit to the ensemble recomputes no other row
            assert not set(ENSEMBLE) & closure, kind
    assert not set(ENSEMBLE) & set(project_imports("hybrid.stages"))


def test_the_members_are_the_jobs_stage_and_other_seeds_of_it():
    assert ensemble_rows.member_seeds(0) == [0, 100]
    assert not set(ensemble_rows.member_seeds(1)) & set(ensemble_rows.member_seeds(2))


def test_the_ensemble_row_scores_each_member_and_the_fusion(tmp_path: Path):
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    results = run_in_process(tmp_path / "run", store, "row=dl_ensemble", "trainer.max_epochs=1")
    (dl_row,) = set(results) - {"dl_ensemble", "cv"}
    ensemble = results["dl_ensemble"]
    for split in ("val", "test"):
        # member 0 is the dl row's own stage: the same numbers, so the two rows pair seed by seed
        assert ensemble[f"{split}_seed0_minFDE"] == pytest.approx(results[dl_row][f"{split}_minFDE"])
        assert f"{split}_seed100_minADE" in ensemble and f"{split}_minADE" in ensemble
    assert ensemble["val_minFDE"] != pytest.approx(ensemble["val_seed100_minFDE"])
    assert len(list((tmp_path / "run" / "stages" / "dl").glob("*/best.ckpt"))) == 2
    (run,) = [r for r in child_runs(experiment_runs(store, "hybrid")) if r.data.tags["row"] == "dl_ensemble"]
    assert run.data.params["ensemble_seeds"] == "0,100"
    curve = MlflowClient(store).get_metric_history(run.info.run_id, "seed100-dl/val_minFDE")
    assert len(curve) == 1  # the second member's per-epoch curve, under its seed
