"""The benchmarks' smoke mode (`python -m benchmarks --quick`) runs end to end and reports every figure,
and the per-agent reference env computes what the batched env computes."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from benchmarks.__main__ import SCALING_FIGURE, levers_markdown, main, targets, work_markdown
from benchmarks.bench_av2 import QUICK_COUNT
from benchmarks.bench_dl import forward_flop_shares
from benchmarks.bench_rl import DT, PerAgentEnv
from hybrid.data.config import SyntheticConfig
from hybrid.data.features import collate, featurise
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.dl.config import ModelConfig
from hybrid.dl.model import HeteroGraphTransformer
from hybrid.rl.config import EnvConfig, RewardConfig, RLConfig
from hybrid.rl.env import SubSceneVecEnv
from hybrid.rl.pool import build_pool
from hybrid.rl.subscene import ground_truth_key_positions
from tests.rl.scenes import make_scene, road_lanes


def test_quick_mode_reports_every_target_and_the_scaling_curves(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'absent.db'}")  # never the repo's store
    out = tmp_path / "performance.md"
    results = main(["--quick", "--out", str(out)])

    figures = {row["figure"]: row["value"] for row in results["targets"]}
    assert len(figures) == 8 and results["pipeline"] == {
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
    assert "| PPO end to end vs the same PPO with the eager fp32 update |" in report
    assert "naive 730" not in report and results["rl"]["ppo_config"]["update"] == "lean"
    assert results["rl"]["ppo_eager_fp32"]["agent_steps_per_s"] > 0
    rollout = results["rl"]["rollout"]  # the bench itself checks that both rollouts are identical
    assert rollout["window_scenes_per_s"] > 0 and rollout["every_segment_scenes_per_s"] > 0
    evaluation = results["eval"]
    for piece in ("policy_rollout", "dl_key_positions"):
        assert evaluation[piece]["fp32_scenes_per_s"] > 0 and evaluation[piece]["bf16_scenes_per_s"] > 0
    assert 0 < evaluation["policy_rollout"]["policy_share_fp32"] < 1 and "## Evaluation cost" in report
    assert results["dl"]["training"]["bf16_over_default"] > 0
    assert results["dl"]["training"]["roofline_bound_over_eager"] > 0
    assert results["rl"]["ppo_roofline"]["bound_over_eager"] > 0
    assert "## The FLOP ceiling of the speed targets" in report
    study = results["study"]  # the committed results/, read from the repository root
    assert study["found"] and "## The committed study by row" in report
    rows = [figures for table in study["tables"].values() for figures in table.values()]
    assert rows and all(0 <= f["training_seconds"] <= f["wall_seconds"] for f in rows)
    assert all(0 < f["evaluation_seconds"] <= f["wall_seconds"] for f in rows)  # medians of per-run parts
    assert any(f["training_seconds"] > 0 for f in rows) and study["first_run_to_last_seconds"] > 0
    assert study["table_seconds"].keys() == study["tables"].keys()
    assert study["tables_seconds"] == pytest.approx(sum(study["table_seconds"].values()))
    assert "## Scaling" in report and f"![scaling]({SCALING_FIGURE})" in report
    assert "## `python -m hybrid.train` by stage" in report and "## Argoverse 2 at scale" in report
    av2 = results["av2"]
    if av2["found"]:  # the shared AV2 sample is present
        assert av2["prepare"]["scenarios"] == av2["iterate"][-1]["scenarios"] == QUICK_COUNT
        assert set(av2["throughput"]) >= {"1", "2"} and all(
            t["scenarios_per_s"] > 0 for t in av2["throughput"].values()
        )
        assert all(point["peak_rss_mib"] >= point["baseline_rss_mib"] > 0 for point in av2["iterate"])
    assert (tmp_path / SCALING_FIGURE).stat().st_size > 0
    assert not list(tmp_path.glob("*.tmp*")) and not (tmp_path / "absent.db").exists()


def test_only_reruns_its_suites_and_keeps_the_others_from_the_report(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'absent.db'}")
    out = tmp_path / "performance.md"
    previous = {"synthetic": {"default_horizon_scenes_per_s": {"wall": 250.0}}, "machine": {"date": "2026-01-02"}}
    out.write_text(f"# Performance\n\n```json\n{json.dumps(previous, indent=2)}\n```\n")
    results = main(["--only", "pipeline", "--out", str(out)])
    assert results["synthetic"] == previous["synthetic"] and results["pipeline"]["found"] is False
    report = out.read_text()
    assert "| synthetic scenes/s, 1 core | 250 | ≥ 200 | yes |" in report
    note = "Measured on this date: pipeline. Carried over unchanged from earlier reports: synthetic from 2026-01-02."
    assert note in report


def test_a_suite_carried_over_from_an_older_report_lacks_newer_figures_without_failing():
    """`--only dl` over a report whose rl block predates `ppo_speedup_vs_eager_fp32` (and dl over one whose dl
    block predates `speedup_vs_eager_fp32`) lists the figures the blocks hold and skips the rest."""
    dl = {"loader_over_training": 14.2, "train_speedup_over_naive": 3.6}
    dl["model"] = {"train_gflops_per_s": 1.0, "matmul_fp32_gflops_per_s": 4.0}
    rl = {"env_256_slots": {"speedup": 72.6}, "ppo_speedup_vs_per_agent": 1.55}
    figures = {name for name, *_ in targets({"dl": dl, "rl": rl})}
    assert "PPO end to end vs per-agent env" in figures and len(figures) == 5
    assert not any("eager fp32" in name for name in figures)
    rl["ppo_speedup_vs_eager_fp32"], dl["speedup_vs_eager_fp32"] = 1.3, 1.1
    assert sum("eager fp32" in name for name, *_ in targets({"dl": dl, "rl": rl})) == 2


@pytest.mark.parametrize("goal_form", ["interpolated", "key"])
def test_per_agent_reference_env_matches_the_batched_env_on_a_lone_agent(goal_form):
    """The speed comparison is fair only if both envs compute the same thing; a lone agent has no mates to
    replay, so observations and rewards must agree step for step."""
    scene = make_scene(np.array([[0.0, 0.0]]), np.array([[8.0, 0.5]]), road_lanes())
    env_cfg, rl_cfg, reward_cfg = EnvConfig(), RLConfig(), RewardConfig(goal_form=goal_form)
    pool = build_pool([scene], ground_truth_key_positions([scene], rl_cfg.key_steps), env_cfg, rl_cfg)
    batched = SubSceneVecEnv(pool, env_cfg, reward_cfg, rl_cfg.key_steps, DT, 1, seed=0, shuffle=False)
    single = PerAgentEnv(pool, env_cfg, reward_cfg, rl_cfg.key_steps, seed=0)
    observation, (reference, _) = batched.reset(), single.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (max(rl_cfg.key_steps), 2)).astype(np.float32)
    for action in actions:
        for key, value in reference.items():
            np.testing.assert_allclose(observation[key][0], value, atol=1e-5, err_msg=key)
        observation, reward, _, _ = batched.step(action[None])
        reference, reference_reward, _, _, _ = single.step(action)
        assert reward[0] == pytest.approx(reference_reward, abs=1e-5)


def test_a_table_computed_by_two_study_runs_spends_the_sum_of_their_spans(tmp_path):
    """Rows of one table from two `dvc repro` runs a day apart: the table took 10 + 5 minutes, not a day."""
    from benchmarks.bench_study import run

    minute, day = 60_000, 86_400_000
    runs = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "table": ["rl_table"] * 3,
            "row": ["spline", "vanilla", "vanilla"],
            "seed": ["0", "0", "1"],
            "profile": ["default"] * 3,
            "git_commit": ["old", "new", "new"],
            "start_time": [0, day, day + minute],
            "end_time": [10 * minute, day + 4 * minute, day + 5 * minute],
        }
    )
    metrics = pd.DataFrame({"run_id": ["b"], "key": ["rl_train_seconds"], "value": [120.0]})
    runs.to_parquet(tmp_path / "runs.parquet")
    metrics.to_parquet(tmp_path / "metrics.parquet")

    study = run(results=tmp_path)

    assert study["table_seconds"] == {"rl_table": pytest.approx(15 * 60)}
    assert study["table_commits"] == {"rl_table": ["new", "old"]}
    assert study["tables"]["rl_table"]["vanilla"]["training_seconds"] == pytest.approx(60.0)  # median of 120, 0


def test_the_levers_beside_the_defaults_are_reported_with_their_one_off_cost():
    assert levers_markdown({"quick": True}) == []
    training = {"bf16_over_default": 0.6, "compiled_over_default": 1.46, "compile_warmup_seconds": 214.0}
    compiled = {"compiled_over_default": 0.98, "compile_warmup_seconds": 19.0}
    lines = levers_markdown({"dl": {"training": training}, "rl": {"ppo_compiled_update": compiled}})
    assert "| DL training epoch | bf16 autocast | 0.60× | |" in lines
    assert "| DL training epoch | `torch.compile(dynamic=True)` of the model | 1.46× | 214 s |" in lines
    assert "| PPO end to end, warm | `torch.compile` of the update's forward | 0.98× | 19 s |" in lines


def test_the_forward_flop_shares_cover_every_part_that_multiplies_and_sum_to_one():
    scenes = generate_scenes(SyntheticConfig(), num_observed=20, num_future=30, dt=0.1, seed=0, count=2)
    shares = forward_flop_shares(
        HeteroGraphTransformer(ModelConfig()), collate([(i, featurise(s)) for i, s in enumerate(scenes)])
    )
    assert {"temporal", "local", "global_interactor", "decoder"} <= set(shares)
    assert sum(shares.values()) == pytest.approx(1.0) and all(share > 0 for share in shares.values())


def test_the_flop_ceiling_section_bounds_both_speed_targets():
    assert work_markdown({"quick": True}) == []
    training = {
        "scenes": 96,
        "batch_size": 16,
        "epoch_gflop": 53.8,
        "eager_fp32_gflops_per_s": 16.4,
        "matmul_fp32_gflops_per_s": 39.8,
        "roofline_bound_over_eager": 39.8 / 16.4,
    }
    shares = {"temporal": 0.37, "local": 0.47, "global_interactor": 0.11, "decoder": 0.05}
    ppo = {"learn_gflop": 412.0, "eager_fp32_gflops_per_s": 8.0, "matmul_fp32_gflops_per_s": 40.0}
    ppo["bound_over_eager"] = 5.0
    lines = work_markdown(
        {
            "dl": {"batch_scenes": 32, "forward_flop_shares": shares, "training": training},
            "rl": {"ppo_roofline": ppo, "ppo_config": {"total_timesteps": 16384}},
        }
    )
    assert "| DL training epoch (96 scenes, batch 16) | 53.8 | 16.4 | 39.8 | 2.43× |" in lines
    assert "| PPO `learn`, end to end (16384 agent-steps) | 412.0 | 8.0 | 40.0 | 5.00× |" in lines
    assert lines.index("| `local` | 47.0% |") < lines.index("| `temporal` | 37.0% |")  # largest first
