"""A recording reads back with rerun's own reader and holds the documented entities and frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import rerun as rr

from hybrid.core.prediction import KeyPositions, Prediction
from hybrid.tracking.recording import RecordedRollout, pick_scenes, record
from tests.eval.scenes import make_lanes, make_scene, square_area


def _scene():
    steps = np.arange(50) * 0.1
    positions = np.stack([np.stack([steps * 10.0, np.zeros(50)], -1), np.stack([steps * 8.0, np.full(50, 3.5)], -1)])
    lanes = make_lanes([np.stack([np.linspace(0, 60, 20), np.zeros(20)], -1)], [[]], 50)
    return make_scene(positions, 20, focal=[True, False], lanes=lanes, drivable_area=square_area(-5, 60))


def test_recording_reads_back_with_entities_and_frames(tmp_path):
    scene = _scene()
    rows = np.array([0, 1])
    future = scene.agents.position[:, 20:][:, None].repeat(2, axis=1)
    prediction = Prediction(future, np.full((2, 2), 0.5, np.float32), np.zeros(2, np.int64), rows)
    keys_at = future[:, :, [9, 19, 29]]
    keys = KeyPositions(
        keys_at, keys_at + 0.1, prediction.probabilities, np.zeros(2, np.int64), rows, np.array([10, 20, 30])
    )
    rollout = RecordedRollout(
        positions=future[:, 0],
        reward_terms={"goal": np.ones((2, 30)), "collision": np.zeros((2, 30)), "speed": np.ones((2, 30))},
        subscene_id=np.array([0, 0]),
    )
    path = record(tmp_path / "run.rrd", [scene], pick_scenes([scene], 8), prediction, keys, rollout)
    assert path.exists() and not list(tmp_path.glob(".*.tmp"))

    entities: set[str] = set()
    timed: set[str] = set()  # entities with data on the frame timeline
    frames: set[int] = set()
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entities.add(str(chunk.entity_path))
        if "frame" in chunk.timeline_names:
            timed.add(str(chunk.entity_path))
            frames.update(chunk.to_record_batch().column("frame").to_pylist())
    root = "/scenes/scene"
    for entity in (
        "map/centerlines",
        "map/drivable_area",
        "agents/history",
        "agents/future",
        "dl/modes",
        "key_positions/raw",
        "key_positions/calibrated",
        "subscenes",
        "rl/agents",
        "rl/reward/goal",
    ):
        assert f"{root}/{entity}" in entities, entity
    # a series per step for every term the rollout carries, whatever its name
    assert {f"{root}/rl/reward/{term}" for term in rollout.reward_terms} <= timed
    assert frames == set(range(30))


def _blueprint_views(path) -> dict[str, dict[str, str]]:
    """The views of a recording's blueprint store: display name → class and origin."""
    reader = rr.chunk.RrdReader(str(path))
    (store,) = reader.blueprints()
    views: dict[str, dict[str, str]] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            (row,) = batch.to_pylist()
            views[row["ViewBlueprint:display_name"][0]] = {
                "class": row["ViewBlueprint:class_identifier"][0],
                "origin": row["ViewBlueprint:space_origin"][0],
            }
    return views


def _tab_names(path) -> list[str]:
    reader = rr.chunk.RrdReader(str(path))
    (store,) = reader.blueprints()
    names = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "ContainerBlueprint:display_name" in batch.schema.names:
            names += [row["ContainerBlueprint:display_name"][0] for row in batch.to_pylist()]
    return sorted(names)


def test_recording_carries_a_blueprint_with_one_tab_per_scene(tmp_path):
    scenes = [_scene(), dataclasses.replace(_scene(), scene_id="other")]
    path = record(tmp_path / "run.rrd", scenes, [0, 1])
    ids = [s.scene_id for s in scenes]
    assert _tab_names(path) == sorted(f"scene {i}" for i in ids)
    views = _blueprint_views(path)
    expected = {}
    for scene_id in ids:
        expected[f"scene {scene_id}"] = {"class": "2D", "origin": f"scenes/{scene_id}"}
        expected[f"scene {scene_id}: reward terms"] = {"class": "TimeSeries", "origin": f"scenes/{scene_id}/rl/reward"}
    assert views == expected


def test_line_and_point_radii_are_screen_points(tmp_path):
    path = record(tmp_path / "run.rrd", [_scene()], [0])
    radii = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(":radii"):
                radii[str(chunk.entity_path)] = [r for row in batch.column(name).to_pylist() for r in row]
    assert {"/scenes/scene/map/centerlines", "/scenes/scene/agents/history"} <= set(radii)
    assert all(r < 0 for values in radii.values() for r in values)  # rerun reads a negative radius as points
