"""How the DL stage's time and peak memory grow with agents per scene, lanes per scene and scenes per batch.

Scenes are grown by tiling one synthetic scene: copies sit `SPACING` m apart, farther than the 50 m
local radius, so a radius-bounded local graph keeps a constant number of sources per agent and its
cost must grow linearly; the global interactor (all agents of a scene) is quadratic by design.
- agents: k tiles of the map, the agents of the first n/8 tiles (8 → 128 agents, map fixed at k tiles);
- lanes: 8 agents (one tile), the map tiled 1 → 16 times;
- scenes: a batch of 1 → 32 copies of the base scene.
Each point runs in a fresh subprocess. Peak memory is the kernel's high-water mark of resident memory
(VmHWM, reset through /proc/self/clear_refs) over the first featurise + training step, above the RSS
before it; it includes the first step's one-time allocations, so small sizes flatten the exponent.
Timed: featurisation of the batch (numpy) and one training step (forward + backward + AdamW).
Each curve gets a least-squares exponent b of time ∝ size^b on log-log axes.

Run: `python -m benchmarks.bench_scaling [--quick]`; prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SPACING = 400.0  # m between tiles, beyond the local radius (and any lane of a neighbouring tile)
AGENTS_PER_TILE = 8
CURVES = {
    "agents": [8, 16, 32, 64, 128],
    "lanes": [1, 2, 4, 8, 16],
    "scenes": [1, 2, 4, 8, 16, 32],
}
QUICK_CURVES = {"agents": [8, 32], "lanes": [1, 4], "scenes": [1, 4]}


def _base_scene():
    from hybrid.data.config import SyntheticConfig
    from hybrid.data.synthetic.generate import generate_scenes

    config = SyntheticConfig(min_agents=AGENTS_PER_TILE, max_agents=AGENTS_PER_TILE)
    for seed in range(64):
        scene = generate_scenes(config, num_observed=20, num_future=30, dt=0.1, seed=seed, count=1)[0]
        if len(scene.agents) == AGENTS_PER_TILE and scene.agents.valid[:, 19].all():
            return scene
    raise RuntimeError(f"no synthetic scene with {AGENTS_PER_TILE} agents all present at the current step")


def tile_scene(scene, map_tiles: int, agent_tiles: int):
    """`map_tiles` translated copies of the scene's map holding the agents of the first `agent_tiles` copies."""
    from hybrid.data.scene import NO_LANE, Agents, DrivableArea, Lanes

    def shifted(array: np.ndarray, copy: int) -> np.ndarray:
        return array + np.array([copy * SPACING, 0.0], array.dtype)

    lanes, count = scene.lanes, len(scene.lanes)

    def reindexed(index: np.ndarray, copy: int) -> np.ndarray:
        return np.where(index == NO_LANE, NO_LANE, index + copy * count).astype(index.dtype)

    copies = range(map_tiles)
    tiled_lanes = Lanes(
        centerline=np.concatenate([shifted(lanes.centerline, c) for c in copies]),
        left_boundary=np.concatenate([shifted(lanes.left_boundary, c) for c in copies]),
        right_boundary=np.concatenate([shifted(lanes.right_boundary, c) for c in copies]),
        turn_direction=np.concatenate([lanes.turn_direction] * map_tiles),
        is_intersection=np.concatenate([lanes.is_intersection] * map_tiles),
        traffic_light=np.concatenate([lanes.traffic_light] * map_tiles),
        predecessors=np.concatenate([reindexed(lanes.predecessors, c) for c in copies]),
        successors=np.concatenate([reindexed(lanes.successors, c) for c in copies]),
        left_neighbor=np.concatenate([reindexed(lanes.left_neighbor, c) for c in copies]),
        right_neighbor=np.concatenate([reindexed(lanes.right_neighbor, c) for c in copies]),
    )
    area = scene.drivable_area
    tiled_area = DrivableArea(
        vertices=np.concatenate([shifted(area.vertices, c) for c in copies]),
        num_vertices=np.concatenate([area.num_vertices] * map_tiles),
    )
    agents, members = scene.agents, range(agent_tiles)
    tiled_agents = Agents(
        id=np.concatenate([np.char.add(agents.id.astype(str), f"_{c}") for c in members]),
        type=np.concatenate([agents.type] * agent_tiles),
        position=np.concatenate([shifted(agents.position, c) for c in members]),
        heading=np.concatenate([agents.heading] * agent_tiles),
        velocity=np.concatenate([agents.velocity] * agent_tiles),
        valid=np.concatenate([agents.valid] * agent_tiles),
        focal=np.concatenate([agents.focal] + [np.zeros_like(agents.focal)] * (agent_tiles - 1)),
        scored=np.concatenate([agents.scored] * agent_tiles),
    )
    return dataclasses.replace(scene, agents=tiled_agents, lanes=tiled_lanes, drivable_area=tiled_area)


def scenes_for(curve: str, size: int) -> list:
    base = _base_scene()
    if curve == "agents":
        tiles = CURVES["agents"][-1] // AGENTS_PER_TILE
        return [tile_scene(base, tiles, size // AGENTS_PER_TILE)]
    if curve == "lanes":
        return [tile_scene(base, size, 1)]
    return [base] * size


def _status_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    raise RuntimeError(f"/proc/self/status has no {field}")


def peak_memory_mib(work) -> float:
    """Peak resident memory that `work()` adds, in MiB (Linux: VmHWM reset to the current RSS first)."""
    Path("/proc/self/clear_refs").write_text("5")
    before = _status_kib("VmRSS")
    work()
    return (_status_kib("VmHWM") - before) / 1024


def measure_point(curve: str, size: int, repeats: int) -> dict:
    """Runs in its own process: featurise + one training step for the point's batch."""
    import torch

    from hybrid.data.features import collate, featurise
    from hybrid.dl.config import ModelConfig
    from hybrid.dl.losses import trajectory_loss
    from hybrid.dl.model import HeteroGraphTransformer
    from hybrid.runtime import configure_threads

    configure_threads(2)
    torch.manual_seed(0)
    scenes = scenes_for(curve, size)
    model = HeteroGraphTransformer(ModelConfig())
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)

    def featurised():
        return collate([(i, featurise(scene)) for i, scene in enumerate(scenes)])

    def train_step(batch) -> None:
        output = model(batch)
        loss = trajectory_loss(output, batch.future, batch.future_valid, "endpoint", "soft")["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    peak = peak_memory_mib(lambda: train_step(featurised()))  # first: later rounds reuse the allocator's pages
    featurise_s, train_s = [], []
    for repeat in range(repeats + 1):  # the first round is the warm-up
        start = time.perf_counter()
        batch = featurised()
        middle = time.perf_counter()
        train_step(batch)
        end = time.perf_counter()
        if repeat:
            featurise_s.append(middle - start)
            train_s.append(end - middle)
    return {
        "size": size,
        "agents": int(sum(len(s.agents) for s in scenes)),
        "lanes": int(sum(len(s.lanes) for s in scenes)),
        "featurise_ms": 1e3 * statistics.median(featurise_s),
        "train_step_ms": 1e3 * statistics.median(train_s),
        "peak_memory_mib": peak,
    }


def exponent(sizes: list[float], values: list[float]) -> float:
    """Least-squares slope of log(value) on log(size)."""
    return float(np.polyfit(np.log(sizes), np.log(values), 1)[0])


def run(quick: bool = False, figure: Path | None = None) -> dict:
    curves = QUICK_CURVES if quick else CURVES
    repeats = 2 if quick else 5
    results: dict = {"repeats": repeats, "tile_spacing_m": SPACING}
    for curve, sizes in curves.items():
        points = []
        for size in sizes:
            command = [sys.executable, "-m", "benchmarks.bench_scaling", "--point", curve, str(size), str(repeats)]
            done = subprocess.run(command, check=True, capture_output=True, text=True, cwd=REPO)
            points.append(json.loads(done.stdout))
        results[curve] = {
            "points": points,
            "exponents": {
                key: exponent(sizes, [max(p[key], 1e-6) for p in points])
                for key in ("featurise_ms", "train_step_ms", "peak_memory_mib")
            },
        }
    if figure is not None:
        draw(results, curves, figure)
        results["figure"] = str(figure)
    return results


def draw(results: dict, curves: dict[str, list[int]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(curves), figsize=(4.2 * len(curves), 7), squeeze=False)
    for column, curve in enumerate(curves):
        data = results[curve]
        sizes = [p["size"] for p in data["points"]]
        for key, label in (("featurise_ms", "featurise"), ("train_step_ms", "train step")):
            axes[0, column].loglog(
                sizes, [p[key] for p in data["points"]], "o-", label=f"{label} (b={data['exponents'][key]:.2f})"
            )
        axes[0, column].set_title(f"time vs {curve}")
        axes[0, column].set_ylabel("ms (median)")
        axes[0, column].legend(fontsize=8)
        peak = [max(p["peak_memory_mib"], 1e-3) for p in data["points"]]
        axes[1, column].loglog(sizes, peak, "s-", color="C2", label=f"b={data['exponents']['peak_memory_mib']:.2f}")
        axes[1, column].set_title(f"peak memory vs {curve}")
        axes[1, column].set_ylabel("peak resident memory added, MiB")
        axes[1, column].legend(fontsize=8)
        for row in (0, 1):
            axes[row, column].set_xlabel(
                {"agents": "agents per scene", "lanes": "map tiles", "scenes": "scenes"}[curve]
            )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two points per curve, two repeats")
    parser.add_argument("--point", nargs=3, metavar=("CURVE", "SIZE", "REPEATS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.point:
        curve, size, repeats = args.point
        print(json.dumps(measure_point(curve, int(size), int(repeats))))
    else:
        print(json.dumps(run(args.quick), indent=2))
