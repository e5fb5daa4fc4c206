"""rerun recordings of evaluated scenes: map, histories, futures, DL modes, key positions, RL rollouts.

One `RecordingStream` per call (never the global one), so jobs sharing a process cannot mix their
recordings. Entity paths, per scene `scenes/<scene_id>/`:

    map/centerlines, map/boundaries, map/drivable_area     static line strips
    agents/history, agents/future                          static line strips (observed, ground truth)
    dl/modes                                               static line strips, labelled with probabilities
    key_positions/raw, key_positions/calibrated            static points
    subscenes                                              current poses, one class id per sub-scene
    rl/agents                                              points on the `frame` timeline (one per future step)
    rl/reward/<term>, rl/reward/total                      scalars on the `frame` timeline (sub-scene means)

Each recording carries its blueprint (the layout the viewer opens with): one tab per scene, holding a
2D view rooted at `scenes/<scene_id>` beside a time-series view of that scene's reward terms. Every layer
is its own entity, so the viewer's blueprint panel toggles the DL modes, key positions and rollout one by
one. Radii are in screen points, so a line stays visible whether the view shows 30 m or 300 m.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from hybrid.core.prediction import KeyPositions, Prediction
from hybrid.data.scene import Scene

# line and point radii in screen points (rerun's negative radii), readable at any zoom
LINE_POINTS = {
    "centerlines": 0.75,
    "boundaries": 1.0,
    "drivable_area": 0.75,
    "history": 2.0,
    "future": 1.5,
    "modes": 1.25,
}
POINT_POINTS = {"key_positions": 4.0, "subscenes": 6.0, "agents": 5.0}


def _line(kind: str) -> float:
    return rr.components.Radius.ui_points(LINE_POINTS[kind])


def _point(kind: str) -> float:
    return rr.components.Radius.ui_points(POINT_POINTS[kind])


@dataclass(frozen=True)
class RecordedRollout:
    """What a recording needs of an RL rollout, for the best mode of each agent (rows as in KeyPositions)."""

    positions: np.ndarray  # [N, F, 2] world frame, one point per future step
    reward_terms: dict[str, np.ndarray]  # each reward term by name, and the weighted "total" → [N, F]
    subscene_id: np.ndarray  # [N] int


def pick_scenes(scenes: list[Scene], count: int) -> list[int]:
    """The most interactive scenes first (the generator's flag, then the number of agents)."""
    score = [(bool(s.metadata.get("interactive", False)), len(s.agents)) for s in scenes]
    order = sorted(range(len(scenes)), key=lambda i: (not score[i][0], -score[i][1], i))
    return order[:count]


def record(
    path: str | Path,
    scenes: list[Scene],
    scene_indices: list[int],
    dl_prediction: Prediction | None = None,
    key_positions: KeyPositions | None = None,
    rollout: RecordedRollout | None = None,
) -> Path:
    """Write one `.rrd` for the chosen scenes; written under a temporary name, then renamed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    stream = rr.RecordingStream("hybrid", recording_id=path.stem)
    stream.save(str(tmp), default_blueprint=blueprint([scenes[i].scene_id for i in scene_indices]))
    for index in scene_indices:
        _record_scene(stream, scenes[index], index, dl_prediction, key_positions, rollout)
    stream.flush()
    stream.disconnect()
    os.replace(tmp, path)
    return path


def blueprint(scene_ids: list[str]) -> rrb.Blueprint:
    """One tab per scene: its 2D view beside the time series of its reward terms, both named by the scene."""
    tabs = [
        rrb.Horizontal(
            rrb.Spatial2DView(origin=f"scenes/{scene_id}", name=f"scene {scene_id}"),
            rrb.TimeSeriesView(origin=f"scenes/{scene_id}/rl/reward", name=f"scene {scene_id}: reward terms"),
            column_shares=[3, 1],
            name=f"scene {scene_id}",
        )
        for scene_id in scene_ids
    ]
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.BlueprintPanel(state="expanded"), rrb.SelectionPanel(state="collapsed"))


def _rows_of(scene_index: int, table_scene_index: np.ndarray) -> np.ndarray:
    return np.flatnonzero(table_scene_index == scene_index)


def _record_scene(
    stream: rr.RecordingStream,
    scene: Scene,
    index: int,
    dl_prediction: Prediction | None,
    key_positions: KeyPositions | None,
    rollout: RecordedRollout | None,
) -> None:
    root = f"scenes/{scene.scene_id}"
    lanes = scene.lanes
    if len(lanes):
        stream.log(
            f"{root}/map/centerlines",
            rr.LineStrips2D(lanes.centerline, radii=_line("centerlines"), colors=[150, 150, 150]),
            static=True,
        )
        boundaries = np.concatenate([lanes.left_boundary, lanes.right_boundary])
        stream.log(
            f"{root}/map/boundaries",
            rr.LineStrips2D(boundaries, radii=_line("boundaries"), colors=[90, 90, 90]),
            static=True,
        )
    if scene.drivable_area is not None and len(scene.drivable_area):
        area = scene.drivable_area
        polygons = [np.vstack([v[:n], v[:1]]) for v, n in zip(area.vertices, area.num_vertices, strict=True)]
        stream.log(
            f"{root}/map/drivable_area",
            rr.LineStrips2D(polygons, radii=_line("drivable_area"), colors=[200, 200, 200]),
            static=True,
        )
    agents = scene.agents
    observed = slice(0, scene.num_observed)
    future = slice(scene.current_step, scene.num_steps)
    history = [agents.position[a, observed][agents.valid[a, observed]] for a in range(len(agents))]
    truth = [agents.position[a, future][agents.valid[a, future]] for a in range(len(agents))]
    colors = np.where(agents.focal[:, None], [[230, 60, 60]], [[60, 110, 230]])
    keep = [a for a in range(len(agents)) if len(history[a]) >= 2]
    stream.log(
        f"{root}/agents/history",
        rr.LineStrips2D(
            [history[a] for a in keep], radii=_line("history"), colors=colors[keep], labels=list(agents.id[keep])
        ),
        static=True,
    )
    keep = [a for a in range(len(agents)) if len(truth[a]) >= 2]
    stream.log(
        f"{root}/agents/future",
        rr.LineStrips2D([truth[a] for a in keep], radii=_line("future"), colors=[40, 170, 60]),
        static=True,
    )
    if dl_prediction is not None:
        rows = _rows_of(index, dl_prediction.scene_index)
        strips = dl_prediction.trajectories[rows].reshape(-1, dl_prediction.trajectories.shape[2], 2)
        labels = [f"p={p:.2f}" for p in dl_prediction.probabilities[rows].reshape(-1)]
        stream.log(
            f"{root}/dl/modes",
            rr.LineStrips2D(strips, radii=_line("modes"), colors=[240, 160, 30], labels=labels),
            static=True,
        )
    if key_positions is not None:
        rows = _rows_of(index, key_positions.scene_index)
        for name in ("raw", "calibrated"):
            points = getattr(key_positions, name)[rows].reshape(-1, 2)
            color = [250, 120, 0] if name == "raw" else [0, 200, 200]
            stream.log(
                f"{root}/key_positions/{name}",
                rr.Points2D(points, radii=_point("key_positions"), colors=color),
                static=True,
            )
    if rollout is not None and key_positions is not None:
        rows = _rows_of(index, key_positions.scene_index)
        current = agents.position[key_positions.agent_index[rows], scene.current_step]
        stream.log(
            f"{root}/subscenes",
            rr.Points2D(current, radii=_point("subscenes"), class_ids=rollout.subscene_id[rows]),
            static=True,
        )
        for term in rollout.reward_terms:
            stream.log(f"{root}/rl/reward/{term}", rr.SeriesLines(names=term), static=True)
        for step in range(rollout.positions.shape[1]):
            stream.set_time("frame", sequence=step)
            stream.log(
                f"{root}/rl/agents",
                rr.Points2D(rollout.positions[rows, step], radii=_point("agents"), class_ids=rollout.subscene_id[rows]),
            )
            for term, values in rollout.reward_terms.items():
                stream.log(f"{root}/rl/reward/{term}", rr.Scalars(float(np.mean(values[rows, step]))))
