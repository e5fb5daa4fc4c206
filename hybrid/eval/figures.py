"""The Figure-4-style panel: the same interactive val scenes under DL-only and hybrid predictions."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hybrid.core.prediction import Prediction
from hybrid.data.scene import Scene


def _draw(ax, scene: Scene, scene_index: int, prediction: Prediction, title: str) -> None:
    if scene.drivable_area is not None:
        for vertices, count in zip(scene.drivable_area.vertices, scene.drivable_area.num_vertices, strict=True):
            ax.fill(vertices[:count, 0], vertices[:count, 1], color="#e6e6e6", zorder=0)
    for centerline in scene.lanes.centerline:
        ax.plot(centerline[:, 0], centerline[:, 1], color="#b0b0b0", lw=0.6, ls="--", zorder=1)
    agents = scene.agents
    rows = np.flatnonzero(prediction.scene_index == scene_index)
    for row in rows:
        agent = prediction.agent_index[row]
        color = "#d62728" if agents.focal[agent] else "#1f77b4"
        observed = agents.valid[agent, : scene.num_observed]
        ax.plot(*agents.position[agent, : scene.num_observed][observed].T, color=color, lw=1.5, zorder=3)
        best = int(np.argmax(prediction.probabilities[row]))
        for mode, trajectory in enumerate(prediction.trajectories[row]):
            ax.plot(
                *trajectory.T,
                color=color,
                lw=1.4 if mode == best else 0.5,
                alpha=0.9 if mode == best else 0.35,
                zorder=2,
            )
        future = agents.valid[agent, scene.num_observed :]
        if agents.focal[agent]:
            ax.plot(*agents.position[agent, scene.num_observed :][future].T, color="#2ca02c", lw=1.2, ls=":", zorder=4)
    focal = np.flatnonzero(agents.focal)
    centre = (
        agents.position[focal[0], scene.current_step] if len(focal) else agents.position[:, scene.current_step].mean(0)
    )
    ax.set_xlim(centre[0] - 35, centre[0] + 35)
    ax.set_ylim(centre[1] - 35, centre[1] + 35)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)


def draw_dl_vs_hybrid(
    scenes: list[Scene], scene_indices: list[int], dl: Prediction, hybrid: Prediction, path: str | Path
) -> Path:
    """One row per scene: DL-only on the left, hybrid (DL + RL) on the right. Focal agent red, truth dotted green."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(len(scene_indices), 2, figsize=(8, 4 * len(scene_indices)), squeeze=False)
    for row, index in enumerate(scene_indices):
        scene = scenes[index]
        _draw(axes[row, 0], scene, index, dl, f"DL only · {scene.city} · {scene.scene_id[-8:]}")
        _draw(axes[row, 1], scene, index, hybrid, f"hybrid DL + RL · {scene.city} · {scene.scene_id[-8:]}")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110, metadata={"Software": None})
    plt.close(fig)
    os.replace(tmp, path)
    return path
