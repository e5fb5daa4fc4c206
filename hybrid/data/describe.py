"""A data card for any list of scenes: per-family statistics and a panel of sample scenes.

`python -m hybrid.data.describe --count 300 --seed 0 --out DIR` generates synthetic scenes and
writes DIR/card.json, DIR/card.md and DIR/scenes.png.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
from collections import defaultdict
from pathlib import Path

import numpy as np

from hybrid.core.files import atomic_write
from hybrid.data.config import SyntheticConfig
from hybrid.data.modality import focal_route_count, is_interactive
from hybrid.data.scene import NO_LANE, Scene, TrafficLight
from hybrid.data.sources import LoadedData
from hybrid.data.synthetic.generate import generate_scenes

PERCENTILES = (5, 25, 50, 75, 95)
log = logging.getLogger(__name__)


def describe(scenes: list[Scene]) -> dict:
    """Per family (`scene.city`) and overall: counts, agents, speed and curvature, multi-modality, interaction."""
    groups: dict[str, list[Scene]] = defaultdict(list)
    for scene in scenes:
        groups[scene.city].append(scene)
    card = {family: _summary(group) for family, group in sorted(groups.items())}
    card["all"] = _summary(scenes)
    return card


def _summary(scenes: list[Scene]) -> dict:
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
        "multimodal_share": float(np.mean([focal_route_count(s) > 1 for s in scenes])),
        "branch_share": float(np.mean([focal_route_count(s, lane_changes=False) > 1 for s in scenes])),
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


PANEL_CONTEXT_M = 80.0  # lane length shown on each side of a branch or merge node
PANEL_MARGIN_M = 12.0
PANEL_MIN_HALF_M = 40.0


def panel_view(scene: Scene) -> tuple[np.ndarray, float]:
    """Centre [2] and half side of a square view that shows what makes the map recognisable.

    The view covers the junction lanes, every branch or merge node of the lane graph with
    `PANEL_CONTEXT_M` of the lanes leading in and out of it (so an on-ramp or an off-ramp shows
    whole), and the focal agent's track; a map without nodes (a plain road) is framed on the
    focal agent. The view never extends past the map.
    """
    agents = scene.agents
    focal = int(np.flatnonzero(agents.focal)[0])
    points = [agents.position[focal][agents.valid[focal]].astype(np.float64)]
    lanes = scene.lanes
    if len(lanes):
        center = lanes.centerline.astype(np.float64)
        lengths = np.linalg.norm(np.diff(center, axis=1), axis=-1).sum(1)
        successors = [[int(n) for n in row if n != NO_LANE] for row in lanes.successors]
        predecessors = [[int(n) for n in row if n != NO_LANE] for row in lanes.predecessors]
        points.append(center[lanes.is_intersection].reshape(-1, 2))
        for lane in range(len(lanes)):
            if len(successors[lane]) > 1:
                points.extend(_walk(center, lengths, successors, successors[lane], forward=True))
            if len(predecessors[lane]) > 1:
                points.extend(_walk(center, lengths, predecessors, predecessors[lane], forward=False))
        if sum(len(p) for p in points[1:]) == 0:  # a plain road: the focal agent's surroundings
            corners = np.array([[-1.0, -1.0], [1.0, 1.0]]) * (PANEL_MIN_HALF_M + PANEL_CONTEXT_M) / 2
            points.append(agents.position[focal, scene.current_step] + corners)
    every = np.concatenate(points)
    low, high = every.min(0) - PANEL_MARGIN_M, every.max(0) + PANEL_MARGIN_M
    if len(lanes):
        map_points = lanes.centerline.reshape(-1, 2)
        low = np.maximum(low, map_points.min(0) - PANEL_MARGIN_M)
        high = np.minimum(high, map_points.max(0) + PANEL_MARGIN_M)
    return 0.5 * (low + high), max(PANEL_MIN_HALF_M, 0.5 * float((high - low).max()))


def _walk(
    center: np.ndarray, lengths: np.ndarray, links: list[list[int]], lanes: list[int], forward: bool
) -> list[np.ndarray]:
    """Centerline points of `lanes` and of their chains along `links` (successors when `forward`),
    whole lanes up to `PANEL_CONTEXT_M`, then the first `PANEL_MARGIN_M`·3 of the next lane (a ramp's
    mouth, say), measured from the node's side."""
    found = []
    num_points = center.shape[1]
    for lane in lanes:
        travelled, current = 0.0, lane
        while True:
            if travelled >= PANEL_CONTEXT_M:
                spacing = float(lengths[current]) / (num_points - 1)
                k = min(num_points, int(np.ceil(3 * PANEL_MARGIN_M / max(spacing, 1e-6))) + 1)
                found.append(center[current, :k] if forward else center[current, -k:])
                break
            found.append(center[current])
            travelled += float(lengths[current])
            if len(links[current]) != 1:
                break
            current = links[current][0]
    return found


def draw_scene_panel(scenes: list[Scene], path: str | Path, count: int = 6) -> None:
    """A PNG of `count` scenes, each framed by `panel_view`: drivable area, lanes, observed history,
    future (dashed), the focal agent (red, with its heading) and stop lines at red or yellow lights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    chosen = scenes[:count]
    columns = min(3, len(chosen))
    rows = int(np.ceil(len(chosen) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(5.5 * columns, 5.5 * rows + 0.5), squeeze=False)
    for ax in axes.ravel()[len(chosen) :]:
        ax.axis("off")
    for ax, scene in zip(axes.ravel(), chosen, strict=False):
        now = scene.current_step
        if scene.drivable_area is not None:
            for polygon, n in zip(scene.drivable_area.vertices, scene.drivable_area.num_vertices, strict=True):
                ax.add_patch(Polygon(polygon[:n], closed=True, facecolor="0.85", edgecolor="none", zorder=0))
        lanes = scene.lanes
        for i in range(len(lanes)):
            ax.plot(*lanes.left_boundary[i].T, color="0.55", linewidth=0.5, zorder=1)
            ax.plot(*lanes.right_boundary[i].T, color="0.55", linewidth=0.5, zorder=1)
            ax.plot(*lanes.centerline[i].T, color="0.7", linewidth=0.5, linestyle=(0, (4, 4)), zorder=1)
        stop = np.isin(lanes.traffic_light[:, now], (TrafficLight.RED, TrafficLight.YELLOW))
        for i in np.flatnonzero(stop):
            color = "red" if lanes.traffic_light[i, now] == TrafficLight.RED else "orange"
            ax.plot(*lanes.centerline[i, 0], marker="s", color=color, markersize=6, markeredgecolor="k", zorder=2)
        agents = scene.agents
        focal = int(np.flatnonzero(agents.focal)[0])
        for a in [*np.flatnonzero(~agents.focal), focal]:
            is_focal = a == focal
            color = "tab:red" if is_focal else "tab:blue"
            past, future = agents.valid[a, : now + 1], agents.valid[a, now + 1 :]
            width = 2.4 if is_focal else 1.0
            ax.plot(*agents.position[a, : now + 1][past].T, color=color, linewidth=width, zorder=3 + is_focal)
            ax.plot(*agents.position[a, now + 1 :][future].T, color=color, linewidth=width, linestyle="--", zorder=3)
            if agents.valid[a, now]:
                ax.plot(*agents.position[a, now], marker="o", color=color, markersize=8 if is_focal else 3.5, zorder=5)
        heading = agents.heading[focal, now]
        ax.annotate(
            "focal",
            xy=agents.position[focal, now],
            xytext=agents.position[focal, now] + 9.0 * np.array([-np.sin(heading), np.cos(heading)]),
            fontsize=8,
            color="tab:red",
            ha="center",
            arrowprops={"arrowstyle": "-", "color": "tab:red", "linewidth": 0.8},
            zorder=6,
        )
        center, half = panel_view(scene)
        ax.set_xlim(center[0] - half, center[0] + half)
        ax.set_ylim(center[1] - half, center[1] + half)
        ax.set_aspect("equal")
        flag = scene.metadata.get("interactive")
        routes = focal_route_count(scene)
        detail = f"seed {scene.metadata['seed']}" if "seed" in scene.metadata else scene.scene_id
        detail += f"  routes={routes}" + ("" if flag is None else f"  interactive={flag}")
        ax.set_title(f"{scene.city}: {detail}", fontsize=8.5)
        ax.tick_params(labelsize=7)
    legend = [
        Line2D([], [], color="tab:red", linewidth=2.4, marker="o", label="focal agent: history, now"),
        Line2D([], [], color="tab:red", linewidth=1.6, linestyle="--", label="focal future"),
        Line2D([], [], color="tab:blue", linewidth=1.0, marker="o", markersize=3.5, label="other agents"),
        Line2D([], [], color="red", marker="s", linestyle="none", markeredgecolor="k", label="red light (stop line)"),
        Line2D([], [], color="orange", marker="s", linestyle="none", markeredgecolor="k", label="yellow light"),
    ]
    figure.legend(handles=legend, loc="lower center", ncol=len(legend), fontsize=9, frameon=False)
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    image = io.BytesIO()
    figure.savefig(image, format="png", dpi=110)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, image.getvalue())
    plt.close(figure)


def _markdown(card: dict) -> str:
    lines = [
        "# Synthetic data card",
        "",
        "| family | scenes | agents mean (min–max) | speed p50 (p5–p95) m/s | multi-modal | branch | interactive |",
        "|---|---|---|---|---|---|---|",
    ]
    for family, row in card.items():
        a, v = row["agents_per_scene"], row["speed_mps"]
        lines.append(
            f"| {family} | {row['scenes']} | {a['mean']:.1f} ({a['min']}–{a['max']}) "
            f"| {v['p50']:.1f} ({v['p5']:.1f}–{v['p95']:.1f}) | {row['multimodal_share']:.2f} "
            f"| {row['branch_share']:.2f} | {row['interaction_fraction']:.2f} |"
        )
    return "\n".join(lines) + "\n"


CARD_FILES = ("card.json", "card.md", "scenes.png")


def write_card(scenes: list[Scene], out: Path) -> dict:
    """The dataset card (JSON + Markdown) and a panel of sample scenes, one per family first."""
    card = describe(scenes)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "card.json", json.dumps(card, indent=2).encode())
    atomic_write(out / "card.md", _markdown(card).encode())
    by_family: dict[str, Scene] = {}
    for scene in scenes:
        by_family.setdefault(scene.city, scene)
    firsts = {id(s) for s in by_family.values()}
    draw_scene_panel([*by_family.values(), *(s for s in scenes if id(s) not in firsts)], out / "scenes.png")
    return card


def ensure_card(loaded: LoadedData) -> dict:
    """The card of the training split, written once per cache.

    The card keeps every scene it describes, so a split beyond the cache's memory budget is described by its
    leading shards within the budget: a random sample, since the files are shuffled before they are sharded.
    """
    path = loaded.cache_dir / "card.json"
    if all((loaded.cache_dir / name).exists() for name in CARD_FILES):
        return json.loads(path.read_text())
    split = loaded.splits["train"] or loaded.splits["val"]
    scenes = split.leading_within_budget()
    if len(scenes) < len(split):
        log.info("dataset card: the first %d of %d scenes (the cache's memory budget)", len(scenes), len(split))
    return write_card(scenes, loaded.cache_dir)


def card_files(loaded: LoadedData) -> list[Path]:
    return [loaded.cache_dir / name for name in CARD_FILES if (loaded.cache_dir / name).exists()]


def main(argv: list[str] | None = None) -> None:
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
