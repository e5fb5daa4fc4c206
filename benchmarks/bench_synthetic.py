"""Speed of the embedded synthetic generator on one core.

Figures (numpy and torch limited to one thread, median of >= 5 repeats after a warm-up):
- scenes/s for the default horizon (20 + 30 steps at 10 Hz), wall clock and process CPU time
  (the CPU figure is what one core delivers when other jobs share the machine);
- scenes/s for the long horizon (50 + 60 steps);
- the share of the time spent drawing maps and agents, simulating, and assembling scenes.

Run: `python -m benchmarks.bench_synthetic [--quick]`; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from threadpoolctl import threadpool_limits

from hybrid.data.config import SyntheticConfig
from hybrid.data.synthetic import generate
from hybrid.data.synthetic.traffic import simulate
from hybrid.runtime import configure_threads


def scenes_per_s(num_observed: int, num_future: int, count: int, repeats: int) -> dict[str, float]:
    """Median wall-clock and CPU scenes/s of `generate_scenes`, one warm-up run first."""
    config = SyntheticConfig()
    generate.generate_scenes(config, num_observed, num_future, 0.1, seed=10_000, count=min(count, 16))
    wall, cpu = [], []
    for repeat in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        generate.generate_scenes(config, num_observed, num_future, 0.1, seed=repeat, count=count)
        wall.append(count / (time.perf_counter() - start_wall))
        cpu.append(count / (time.process_time() - start_cpu))
    return {"wall": statistics.median(wall), "cpu": statistics.median(cpu)}


def stage_shares(count: int) -> dict[str, float]:
    """CPU time per scene (ms) of the three stages of `_generate`, default horizon."""
    config = SyntheticConfig()
    drafts = [generate._new_draft(config, generate.scene_seed(0, i)) for i in range(count)]
    start = time.process_time()
    for draft in drafts:
        generate._draw(draft, config, 50, 0.1)
    drawn = time.process_time()
    batch = generate.SCENES_PER_BATCH
    motions = []
    for k in range(0, count, batch):
        motions.extend(simulate([d.setup for d in drafts[k : k + batch]], 50, 0.1))
    simulated = time.process_time()
    for draft, motion in zip(drafts, motions, strict=True):
        if motion.plan.on_map.all(0).any():
            generate._assemble(draft, motion, config, 20, 0.1)
    assembled = time.process_time()
    per_scene = 1e3 / count
    return {
        "draw_ms": (drawn - start) * per_scene,
        "simulate_ms": (simulated - drawn) * per_scene,
        "assemble_ms": (assembled - simulated) * per_scene,
    }


def run(quick: bool = False) -> dict:
    repeats, count = (5, 64) if quick else (7, 256)
    configure_threads(1)
    with threadpool_limits(limits=1):
        return {
            "threads": 1,
            "repeats": repeats,
            "default_horizon_scenes_per_s": scenes_per_s(20, 30, count, repeats),
            "long_horizon_scenes_per_s": scenes_per_s(50, 60, count // 4, repeats),
            "stage_cpu_ms_per_scene": stage_shares(count),
        }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    print(json.dumps(run(parser.parse_args().quick), indent=2))
