"""The config tree composes for every group option, and bad values are rejected naming the key."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from hybrid.config import register_configs, to_config
from hybrid.stages import StageRunner, check_rows

CONF = Path(__file__).resolve().parents[1] / "conf"
register_configs()


def _compose(*overrides: str, hydra: bool = False):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)


@pytest.mark.parametrize(
    "group",
    [
        "data",
        "model",
        "trainer",
        "policy",
        "env",
        "reward",
        "rl",
        "eval",
        "stage",
        "tracking",
        "predict",
        "profile",
        "row",
    ],
)
def test_every_group_option_composes_and_sets_its_values(group):
    # the default profile comes after the groups in conf/config.yaml's defaults list, so its values win
    later = group not in ("profile", "row", "ablation")
    applied_later = _leaves(OmegaConf.to_container(OmegaConf.load(CONF / "profile" / "default.yaml"))) if later else {}
    for option in sorted((CONF / group).glob("*.yaml")):
        extra = ["data.root=/some/where"] if group == "data" and option.stem != "synthetic" else []
        config = to_config(_compose(f"{group}={option.stem}", *extra))
        global_package = option.read_text().startswith("# @package _global_")
        set_here = _leaves(OmegaConf.to_container(OmegaConf.load(option)))
        if not global_package:
            set_here = {(group, *path): value for path, value in set_here.items()}
        assert set_here, f"{option} sets nothing"
        for path, value in set_here.items():
            if "defaults" in path or value == "???" or (isinstance(value, str) and "${" in value):
                continue  # the defaults list, a required key given above, an interpolation
            value = applied_later.get(path, value)
            node = config
            for key in path:
                node = node[key] if isinstance(node, dict) else getattr(node, key)
            expected = value if not isinstance(value, list) else list(value)
            actual = list(node) if isinstance(node, tuple | list) else node
            assert actual == expected, f"{option}: {'.'.join(map(str, path))} = {actual!r}, the yaml says {value!r}"


def _leaves(tree: object, prefix: tuple = ()) -> dict[tuple, object]:
    """Every leaf of a yaml tree by its key path (lists are leaves)."""
    if not isinstance(tree, dict):
        return {prefix: tree}
    return {path: value for key, child in tree.items() for path, value in _leaves(child, (*prefix, key)).items()}


def test_rows_set_what_the_table_varies():
    vanilla = to_config(_compose("row=vanilla"))
    assert (vanilla.policy.name, vanilla.env.kinematics, vanilla.row_name) == ("mlp", False, "vanilla")
    paper = to_config(_compose("row=transformer_kin"))
    assert (paper.policy.name, paper.env.kinematics, paper.policy.context) == ("transformer", True, "lanes")
    ours = to_config(_compose("row=transformer_kin_agents"))
    assert (ours.policy.name, ours.env.kinematics, ours.policy.context) == ("transformer", True, "lanes_agents")
    for row, name in (("transformer_kin_residual", "transformer"), ("vanilla_kin_residual", "mlp")):
        residual = to_config(_compose(f"row={row}"))
        assert (residual.policy.name, residual.policy.action, residual.env.kinematics) == (name, "residual", True)
        assert (residual.reward.goal_form, residual.reward.goal_sigma, residual.row_name) == ("spline", 0.5, row)
    assert to_config(_compose("row=transformer_kin")).policy.action == "direct"  # the paper's stays as printed
    for row in ("none", "type_attr", "dir_attr_type_stack", "type_attr_dir_stack"):
        assert to_config(_compose(f"row={row}")).model.heterogeneity == row


def test_hybrid_residual_is_the_hybrid_on_table_3s_residual_policy():
    """The main table's residual hybrid drives Table 3's residual policy (the same policy, env, reward, tracker
    and PPO settings; the Table 3 row alone skips the checkpoint evaluations); only the hybrid row runs, under
    its own name, and row=main is the paper's job unchanged."""
    hybrid = to_config(_compose("row=hybrid_residual"))
    table3 = to_config(_compose("row=transformer_kin_residual"))
    assert (hybrid.stage.name, hybrid.stage.rows) == ("hybrid", ["hybrid"])
    assert (hybrid.policy, hybrid.env, hybrid.reward, hybrid.tracker) == (
        table3.policy,
        table3.env,
        table3.reward,
        table3.tracker,
    )
    assert dataclasses.replace(table3.rl, checkpoint_eval_every=hybrid.rl.checkpoint_eval_every) == hybrid.rl
    assert StageRunner._hybrid_row_name(SimpleNamespace(cfg=hybrid)) == "hybrid_residual"
    paper = to_config(_compose("row=main"))
    assert paper == to_config(_compose()) and StageRunner._hybrid_row_name(SimpleNamespace(cfg=paper)) == "hybrid"


@pytest.mark.parametrize(
    ("row", "stage", "rows"),
    [
        ("cv", "baseline", ["cv"]),
        ("lane_follow", "baseline", ["lane_follow"]),
        ("dl", "dl", ["dl"]),
        ("hybrid", "hybrid", ["hybrid"]),
        ("tracker", "rl", ["tracker"]),
        ("dl_tracker", "hybrid", ["dl_tracker"]),
    ],
)
def test_predictor_rows_select_one_row_of_their_stage(row, stage, rows):
    config = to_config(_compose(f"row={row}"))
    assert (config.stage.name, config.stage.rows, config.row_name) == (stage, rows, None)


@pytest.mark.parametrize(
    ("ablation", "stage", "params"),
    [
        ("dl_table", "dl", {"row": "none,type_attr,dir_attr_type_stack,type_attr_dir_stack", "seed": "0,1,2"}),
        (
            "rl_table",
            "rl",
            {
                "row": "vanilla,vanilla_kin,transformer,transformer_kin,transformer_kin_agents,vanilla_kin_residual,"
                "transformer_kin_residual,vanilla_kin_dagger,transformer_kin_dagger",
                "seed": "0,1,2",
            },
        ),
        ("main_table", "hybrid", {"row": "main,hybrid_residual", "seed": "0,1,2"}),
        ("reward_weights", "rl", {"reward": "accuracy,paper,safety", "reward.alpha": "0.5,0.6,0.8,1.0"}),
    ],
)
def test_ablations_are_sweeps(ablation, stage, params):
    cfg = _compose(f"ablation={ablation}", hydra=True)
    assert cfg.hydra.mode.name == "MULTIRUN"
    assert cfg.stage.name == stage and cfg.tracking.ablation == ablation and cfg.tracking.experiment == ablation
    assert OmegaConf.to_container(cfg.hydra.sweeper.params) == params


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("reward.alpha=1.5", "reward.alpha"),
        ("model.attribute=bogus", "model.attribute"),
        ("model.stack=bogus", "model.stack"),
        ("data.num_observed=1", "data.num_observed"),
        ("policy.name=lstm", "policy.name"),
        ("policy.action=teleport", "policy.action"),
        ("env.lookahead_steps=[5,1]", "env.lookahead_steps"),
        ("reward.goal_form=bezier", "reward.goal_form"),
        ("+reward.weights.speedd=0.1", r"reward\.weights.*'speedd'.*\['goal', 'smooth', 'collision'"),
        ("reward.weights.collision=-1", r"reward\.weights\.collision"),
    ],
)
def test_bad_values_are_rejected_with_their_key(override, message):
    with pytest.raises(ValueError, match=message):
        to_config(_compose(override))


def test_an_unknown_row_is_rejected_with_its_key_before_the_stage_runs():
    with pytest.raises(ValueError, match=r"stage\.rows"):
        check_rows(to_config(_compose("stage.rows=[cv,nonsense]")))


def test_wrong_types_and_unknown_keys_are_rejected():
    with pytest.raises(ConfigCompositionException, match=r"trainer\.max_epochs"):
        _compose("trainer.max_epochs=many")
    with pytest.raises(Exception, match="nonexistent"):
        _compose("model.nonexistent=1")


def test_real_data_needs_a_root():
    with pytest.raises(Exception, match="root"):
        to_config(_compose("data=av1"))


@pytest.mark.parametrize(
    ("preset", "row"),
    [("accuracy", "w0.8-0.1-0.25_a0.6"), ("paper", "w0.6-0.1-0.5_a0.6"), ("safety", "w0.4-0.1-1_a0.6")],
)
def test_reward_presets_keep_the_row_names_of_the_committed_results(preset, row):
    """`results/` and `reports/reward_weights.md` name the reward_weights rows so; the weights add in the paper's
    order (goal, smooth, collision), the float order of the total."""
    config = to_config(_compose("ablation=reward_weights", f"reward={preset}", "reward.alpha=0.6"))
    assert list(config.reward.weights) == ["goal", "smooth", "collision"]
    assert StageRunner._rl_row_name(SimpleNamespace(cfg=config)) == row
