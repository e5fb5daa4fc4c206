"""What scoring a row costs: the evaluation rollouts and DL inference, fp32 beside bf16 autocast.

At `profile=default` the rows spend more time scoring than training: each Table 3 row rolls its policy out
over 1000 val scenes twice (untrained and trained), and the hybrid rolls out every one of its six modes over
1000 val and 250 test scenes. This suite times those pieces on synthetic scenes at one torch thread (what
each of the study's three jobs gets, `params.yaml`):

- `policy_rollout`: the Transformer policy of `row=transformer_kin` (its initial weights; the forward costs
  the same trained or not) driving ground-truth key positions, scenes/s in fp32 and under bf16 autocast,
  alternating, with the share of the fp32 rollout spent in the policy's forward and the largest position
  difference bf16 makes (on the initial weights: how far bf16 would move a committed number is only known
  from a trained policy); and fp32 at other numbers of slots per policy forward, each checked for
  trajectories identical to the default's;
- `tracker_rollout`: the same rollout driven by the non-learned tracker, the env's own cost without a policy;
- `dl_key_positions`: the default DL model's key positions (forward, decode, calibration), scenes/s, fp32
  and bf16.

bf16 is not what the rows run: the committed tables are fp32. Prints JSON: `python -m benchmarks.bench_eval`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path

import numpy as np
import torch

from benchmarks.bench_dl import median_seconds
from hybrid.config import Config
from hybrid.core.prediction import KeyPositions
from hybrid.data.config import SyntheticConfig
from hybrid.data.scene import Scene
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.dl.model import ModelOutput
from hybrid.dl.module import TrajectoryModule
from hybrid.dl.predictor import DLPredictor
from hybrid.rl import rollout
from hybrid.rl.rollout import RLPredictor, TrackerPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.runtime import configure_threads

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
THREADS = 1  # one of the study's jobs
PRECISIONS = ("fp32", "bf16")
CHUNKS = (512, 2048, 8192)  # slots per policy forward (`hybrid.rl.rollout._POLICY_CHUNK`, default 2048)


def default_config(row: str) -> Config:
    """The config of `python -m hybrid.train profile=default row=<row>`, composed by Hydra."""
    from hydra import compose, initialize_config_dir

    from hybrid.config import register_configs, to_config

    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return to_config(compose("config", overrides=["profile=default", f"row={row}"]))


def alternate(run: Callable[[str], object], repeats: int) -> tuple[dict[str, float], dict[str, object]]:
    """Median seconds of `run(precision)` per precision, the precisions alternating after one warm-up each,
    and the last output of each."""
    seconds: dict[str, list[float]] = {name: [] for name in PRECISIONS}
    outputs: dict[str, object] = {}
    for name in PRECISIONS:
        run(name)
    for _ in range(repeats):
        for name in PRECISIONS:
            started = time.perf_counter()
            outputs[name] = run(name)
            seconds[name].append(time.perf_counter() - started)
    return {name: statistics.median(values) for name, values in seconds.items()}, outputs


def autocast(precision: str) -> torch.autocast:
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")


def policy_rollout(cfg: Config, scenes: list[Scene], keys: KeyPositions, repeats: int) -> dict[str, float]:
    predictor = RLPredictor.untrained(cfg.policy, cfg.env, cfg.reward, cfg.rl, seed=0, tracker_cfg=cfg.tracker)
    predictor.policy.action_net.register_forward_hook(lambda _module, _input, mean: mean.float())
    act, policy_seconds = predictor.act, [0.0]

    def timed_act(observation: dict[str, np.ndarray]) -> np.ndarray:
        started = time.perf_counter()
        actions = act(observation)
        policy_seconds[0] += time.perf_counter() - started
        return actions

    predictor.act = timed_act

    def run(precision: str):
        with autocast(precision):
            return predictor.rollout(scenes, keys)

    seconds, outputs = alternate(run, repeats)
    policy_seconds[0] = 0.0
    started = time.perf_counter()
    run("fp32")
    policy_share = policy_seconds[0] / (time.perf_counter() - started)
    steps = int(keys.calibrated.shape[0]) * int(np.max(cfg.rl.key_steps))
    fp32, bf16 = outputs["fp32"].trajectories, outputs["bf16"].trajectories
    return {
        **{f"{name}_scenes_per_s": len(scenes) / seconds[name] for name in PRECISIONS},
        **{f"{name}_agent_steps_per_s": steps / seconds[name] for name in PRECISIONS},
        "bf16_speedup": seconds["fp32"] / seconds["bf16"],
        "policy_share_fp32": policy_share,
        "bf16_max_abs_position_difference_m": float(np.nanmax(np.abs(fp32 - bf16))),
        "default_chunk": rollout._POLICY_CHUNK,
        "fp32_by_chunk": by_chunk(predictor, scenes, keys, fp32, repeats),
    }


def by_chunk(
    predictor: RLPredictor, scenes: list[Scene], keys: KeyPositions, reference: np.ndarray, repeats: int
) -> dict[str, dict]:
    """fp32 scenes/s at each of `CHUNKS` slots per policy forward, and whether the trajectories equal `reference`."""
    default, figures = rollout._POLICY_CHUNK, {}
    try:
        for chunk in CHUNKS:
            rollout._POLICY_CHUNK = chunk
            seconds = median_seconds(lambda: predictor.rollout(scenes, keys), repeats, warmup=1)
            same = np.array_equal(predictor.rollout(scenes, keys).trajectories, reference, equal_nan=True)
            figures[str(chunk)] = {"scenes_per_s": len(scenes) / seconds, "identical_to_default": same}
    finally:
        rollout._POLICY_CHUNK = default
    return figures


def tracker_rollout(cfg: Config, scenes: list[Scene], keys: KeyPositions, repeats: int) -> dict[str, float]:
    tracker = TrackerPredictor(cfg.tracker, cfg.env, cfg.reward, cfg.rl)
    seconds = median_seconds(lambda: tracker.rollout(scenes, keys), repeats, warmup=1)
    return {"scenes_per_s": len(scenes) / seconds}


def dl_key_positions(cfg: Config, scenes: list[Scene], repeats: int) -> dict[str, float]:
    torch.manual_seed(0)
    module = TrajectoryModule.from_configs(cfg.model, cfg.trainer)
    module.register_forward_hook(
        lambda _module, _input, out: ModelOutput(*(getattr(out, f.name).float() for f in fields(out)))
    )
    predictor = DLPredictor(module)

    def run(precision: str):
        with autocast(precision):
            return predictor.key_positions(scenes)[0]

    seconds, outputs = alternate(run, repeats)
    fp32, bf16 = outputs["fp32"].raw, outputs["bf16"].raw
    return {
        **{f"{name}_scenes_per_s": len(scenes) / seconds[name] for name in PRECISIONS},
        "bf16_speedup": seconds["fp32"] / seconds["bf16"],
        "bf16_max_abs_key_difference_m": float(np.abs(fp32 - bf16).max()),
    }


def run(quick: bool = False) -> dict:
    configure_threads(THREADS)
    count, repeats = (20, 1) if quick else (120, 3)
    scenes = generate_scenes(SyntheticConfig(), num_observed=20, num_future=30, dt=0.1, seed=0, count=count)
    policy_cfg, tracker_cfg, dl_cfg = (default_config(row) for row in ("transformer_kin", "tracker", "dl"))
    keys = ground_truth_key_positions(scenes, policy_cfg.rl.key_steps)
    return {
        "scenes": count,
        "repeats": repeats,
        "threads": THREADS,
        "agents": int(keys.calibrated.shape[0]),
        "policy_rollout": policy_rollout(policy_cfg, scenes, keys, repeats),
        "tracker_rollout": tracker_rollout(tracker_cfg, scenes, keys, repeats),
        "dl_key_positions": dl_key_positions(dl_cfg, scenes, repeats),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    print(json.dumps(run(quick=parser.parse_args().quick), indent=2))
