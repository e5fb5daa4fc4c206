import dataclasses
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from hybrid import imitation_rows
from hybrid.core.hashing import import_closure, project_imports
from hybrid.core.validation import ConfigError
from hybrid.imitation_rows import DAGGER_CONFIG, dagger_config, register_rows
from hybrid.rl.config import RLConfig
from hybrid.rl.imitation import ImitationConfig
from hybrid.stages import ROW_MODULES, SCORING_MODULES
from tests.cli import TINY_RL, child_runs, experiment_runs, run_in_process

IMITATION = ("hybrid.imitation_rows", "hybrid.rl.imitation")


def test_the_dagger_rows_key_only_their_own_runs():
    register_rows()
    assert {"vanilla_kin_dagger", "transformer_kin_dagger"} <= set(ROW_MODULES)
    for kind, modules in ROW_MODULES.items():
        closure = set(import_closure(*SCORING_MODULES, *modules))
        if kind.endswith("_dagger"):
            assert set(IMITATION) <= closure, kind
        else:  # an edit to the imitation code recomputes no PPO, DL or reference row
            assert not set(IMITATION) & closure, kind
    assert not set(IMITATION) & set(project_imports("hybrid.stages"))


def test_the_clone_learns_on_ppos_budget_in_whole_episodes():
    # the default profile: 80,000 agent-steps on 64 slots of 30 steps
    default = dagger_config(RLConfig(total_timesteps=80_000, num_envs=64), horizon=30)
    assert (default.episodes, default.dagger_episodes) == (41, 20)  # 78,720 agent-steps, then 38,400 a round
    measured = {"episodes": DAGGER_CONFIG.episodes, "dagger_episodes": DAGGER_CONFIG.dagger_episodes}
    assert dataclasses.replace(default, **measured) == DAGGER_CONFIG  # the fits are the measured ones
    tiny = dagger_config(RLConfig(total_timesteps=64, num_envs=8), horizon=30)  # under one episode: one
    assert (tiny.episodes, tiny.dagger_episodes) == (1, 1)


@pytest.fixture()
def store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A fresh store, and DAgger at a test's scale: three fits of one epoch (on one episode each: TINY_RL's
    budget is under one)."""
    monkeypatch.setattr(imitation_rows, "DAGGER_CONFIG", ImitationConfig(rounds=3, epochs=1))
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


def test_a_dagger_row_clones_the_tracker_and_is_scored_beside_the_references(tmp_path: Path, store: str):
    results = run_in_process(tmp_path / "run", store, "stage=rl", "row=vanilla_kin_dagger", *TINY_RL)
    assert set(results) == {"vanilla_kin_dagger", "spline", "tracker"}
    cloned = results["vanilla_kin_dagger"]
    for metric in ("val_minADE", "val_minFDE", "val_feasible_rate", "val_goal_reach_rate"):
        assert metric in cloned
    assert "val_untrained_minADE" not in cloned  # no PPO, no untrained check: its weights are the PPO row's
    (run,) = [r for r in child_runs(experiment_runs(store, "hybrid")) if r.data.tags["row"] == "vanilla_kin_dagger"]
    assert run.data.tags["rl_stage"] == "trained"
    losses = MlflowClient(store).get_metric_history(run.info.run_id, "dagger_loss")
    assert [m.step for m in sorted(losses, key=lambda m: m.step)] == [0, 1, 2]
    samples = MlflowClient(store).get_metric_history(run.info.run_id, "dagger_samples")
    assert sorted(m.value for m in samples) == sorted({m.value for m in samples})  # each round adds states
    assert (tmp_path / "run" / "stages" / "rl_dagger").is_dir()


def test_a_dagger_row_refuses_a_job_whose_policy_is_not_its_own(tmp_path: Path, store: str):
    with pytest.raises(ConfigError, match=r"stage\.rows.*transformer_kin_dagger.*policy=mlp"):
        run_in_process(tmp_path / "run", store, "stage=rl", "row=transformer_kin_dagger", "policy=mlp", *TINY_RL)
