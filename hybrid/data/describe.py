"""A data card for any list of scenes: per-family statistics and a panel of sample scenes.

`python -m hybrid.data.describe --count 300 --seed 0 --out DIR` generates synthetic scenes and
writes DIR/card.json, DIR/card.md and DIR/scenes.png.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from hybrid.data.geometry import project_to_polylines
from hybrid.data.scene import NO_LANE, Scene, TrafficLight

PERCENTILES = (5, 25, 50, 75, 95)


def describe(scenes: list[Scene]) -> dict:
    """Per family (`scene.city`) and overall: counts, agents, speed and curvature, multi-modality, interaction."""
    from hybrid.data.synthetic.generate import is_interactive

    groups: dict[str, list[Scene]] = defaultdict(list)
    for scene in scenes:
        groups[scene.city].append(scene)
    card = {family: _summary(group, is_interactive) for family, group in sorted(groups.items())}
    card["all"] = _summary(scenes, is_interactive)
    return card


def _summary(scenes: list[Scene], is_interactive) -> dict:
    agents = np.array([len(s.agents) for s in scenes])
    speeds, curvatures = [], []
    for scene in scenes:
        valid = scene.agents.valid
        speeds.append(np.linalg.norm(scene.agents.velocity, axis=-1)[valid])
        curvatures.append(_path_curvature(scene))
    speed = np.concatenate(speeds)
    curvature = np.concatenate(curvatures)
    return {
        "scenes": len(scenes),
        "agents_per_scene": {"mean": float(agents.mean()), "min": int(agents.min()), "max": int(agents.max())},
        "speed_mps": _percentiles(speed),
        "abs_curvature_per_m": _percentiles(np.abs(curvature)),
        "multimodal_share": float(np.mean([_focal_route_count(s) > 1 for s in scenes])),
        "interaction_fraction": float(np.mean([is_interactive(s) for s in scenes])),
    }


def _percentiles(values: np.ndarray) -> dict:
    if values.size == 0:
        return {f"p{p}": None for p in PERCENTILES}
    return {f"p{p}": float(v) for p, v in zip(PERCENTILES, np.percentile(values, PERCENTILES), strict=True)}


def _path_curvature(scene: Scene) -> np.ndarray:
    """Yaw rate / speed along every moving agent's track, from consecutive valid headings."""
    agents = scene.agents
    both = agents.valid[:, 1:] & agents.valid[:, :-1]
    turn = np.angle(np.exp(1j * np.diff(agents.heading, axis=1)))
    step = np.linalg.norm(np.diff(agents.position, axis=1), axis=-1)
    moving = both & (step > 0.3)
    return turn[moving] / step[moving]


def _focal_route_count(scene: Scene) -> int:
    """Distinct lane sequences the focal agent can follow within its true future travel distance."""
    if not scene.has_map:
        return 1
    agents, lanes = scene.agents, scene.lanes
    focal = int(np.flatnonzero(agents.focal)[0])
    now = scene.current_step
    position, heading = agents.position[focal, now], agents.heading[focal, now]
    future = agents.position[focal, now:][agents.valid[focal, now:]]
    budget = float(np.linalg.norm(np.diff(future, axis=0), axis=-1).sum())
    center = lanes.centerline.astype(np.float64)
    distance, projected, tangent = project_to_polylines(position[None].astype(np.float64), center)
    aligned = np.abs(np.angle(np.exp(1j * (tangent[0] - heading)))) < np.pi / 4
    lane = int(np.argmin(np.where(aligned, distance[0], np.inf)))
    lengths = np.linalg.norm(np.diff(center, axis=1), axis=-1)
    driven = np.linalg.norm(center[lane] - projected[0, lane], axis=-1).argmin()  # nearest point on the lane
    remaining = float(lengths[lane, driven:].sum())
    return _count_routes(lanes.successors, lengths.sum(1), lane, budget - remaining)


def _count_routes(successors: np.ndarray, lengths: np.ndarray, lane: int, budget: float) -> int:
    if budget <= 0:
        return 1
    nexts = [int(s) for s in successors[lane] if s != NO_LANE]
    if not nexts:
        return 1
    return sum(_count_routes(successors, lengths, n, budget - float(lengths[n])) for n in nexts)


def draw_scene_panel(scenes: list[Scene], path: str | Path, count: int = 6) -> None:
    """A PNG of `count` scenes: drivable area, lanes, observed history, future (dashed), focal agent, red lights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    chosen = scenes[:count]
    columns = min(3, len(chosen))
    rows = int(np.ceil(len(chosen) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(6 * columns, 6 * rows), squeeze=False)
    for ax in axes.ravel()[len(chosen) :]:
        ax.axis("off")
    for ax, scene in zip(axes.ravel(), chosen, strict=False):
        now = scene.current_step
        if scene.drivable_area is not None:
            for polygon, n in zip(scene.drivable_area.vertices, scene.drivable_area.num_vertices, strict=True):
                ax.add_patch(Polygon(polygon[:n], closed=True, facecolor="0.88", edgecolor="none", zorder=0))
        lanes = scene.lanes
        for i in range(len(lanes)):
            ax.plot(*lanes.left_boundary[i].T, color="0.6", linewidth=0.5, zorder=1)
            ax.plot(*lanes.right_boundary[i].T, color="0.6", linewidth=0.5, zorder=1)
            ax.plot(*lanes.centerline[i].T, color="0.45", linewidth=0.6, linestyle=(0, (4, 4)), zorder=1)
            if lanes.traffic_light[i, now] in (TrafficLight.RED, TrafficLight.YELLOW):
                color = "red" if lanes.traffic_light[i, now] == TrafficLight.RED else "orange"
                ax.plot(*lanes.centerline[i, 0], marker="s", color=color, markersize=5, zorder=2)
        agents = scene.agents
        for a in range(len(agents)):
            focal = bool(agents.focal[a])
            color = "tab:red" if focal else "tab:blue"
            past = agents.valid[a, : now + 1]
            future = agents.valid[a, now + 1 :]
            ax.plot(*agents.position[a, : now + 1][past].T, color=color, linewidth=2.2 if focal else 1.2, zorder=3)
            ax.plot(
                *agents.position[a, now + 1 :][future].T,
                color=color,
                linewidth=1.6 if focal else 0.9,
                linestyle="--",
                zorder=3,
            )
            if agents.valid[a, now]:
                ax.plot(*agents.position[a, now], marker="o", color=color, markersize=6 if focal else 3.5, zorder=4)
        focal_index = int(np.flatnonzero(agents.focal)[0])
        center = agents.position[focal_index, now]
        ax.set_xlim(center[0] - 60, center[0] + 60)
        ax.set_ylim(center[1] - 60, center[1] + 60)
        ax.set_aspect("equal")
        flag = scene.metadata.get("interactive")
        ax.set_title(f"{scene.city}  {scene.scene_id}" + ("" if flag is None else f"  interactive={flag}"), fontsize=9)
        ax.tick_params(labelsize=7)
    figure.tight_layout()
    _atomic_write(Path(path), lambda handle: figure.savefig(handle, format="png", dpi=110))
    plt.close(figure)


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "wb") as handle:
            write(handle)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _markdown(card: dict) -> str:
    lines = [
        "# Synthetic data card",
        "",
        "| family | scenes | agents mean (min–max) | speed p50 (p5–p95) m/s | multi-modal | interactive |",
        "|---|---|---|---|---|---|",
    ]
    for family, row in card.items():
        a, v = row["agents_per_scene"], row["speed_mps"]
        lines.append(
            f"| {family} | {row['scenes']} | {a['mean']:.1f} ({a['min']}–{a['max']}) "
            f"| {v['p50']:.1f} ({v['p5']:.1f}–{v['p95']:.1f}) | {row['multimodal_share']:.2f} "
            f"| {row['interaction_fraction']:.2f} |"
        )
    return "\n".join(lines) + "\n"


CARD_FILES = ("card.json", "card.md", "scenes.png")


def write_card(scenes: list[Scene], out: Path) -> dict:
    """The dataset card (JSON + Markdown) and a panel of sample scenes, one per family first."""
    card = describe(scenes)
    _atomic_write(out / "card.json", lambda h: h.write(json.dumps(card, indent=2).encode()))
    _atomic_write(out / "card.md", lambda h: h.write(_markdown(card).encode()))
    by_family: dict[str, Scene] = {}
    for scene in scenes:
        by_family.setdefault(scene.city, scene)
    firsts = {id(s) for s in by_family.values()}
    draw_scene_panel([*by_family.values(), *(s for s in scenes if id(s) not in firsts)], out / "scenes.png")
    return card


def main(argv: list[str] | None = None) -> None:
    from hybrid.data.config import SyntheticConfig
    from hybrid.data.synthetic.generate import generate_scenes

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-observed", type=int, default=20)
    parser.add_argument("--num-future", type=int, default=30)
    parser.add_argument("--dt", type=float, default=0.1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    scenes = generate_scenes(
        SyntheticConfig(), args.num_observed, args.num_future, args.dt, args.seed, args.count, progress=True
    )
    card = write_card(scenes, args.out)
    print(_markdown(card))


if __name__ == "__main__":
    main()
