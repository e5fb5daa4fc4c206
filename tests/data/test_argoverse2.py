"""Argoverse 2 loader through the official av2 API: the shared scenario and maps, and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from av2.map.map_api import ArgoverseStaticMap

from hybrid.data.argoverse2 import load_av2_scenario, map_drivable_area, map_lanes, turn_directions
from hybrid.data.errors import DataError
from hybrid.data.scene import NO_LANE, TrafficLight, TurnDirection

SCENARIO_ID = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"


@pytest.fixture
def scenario_dir(shared_data: Path) -> Path:
    return shared_data / "av2" / "forecasting" / SCENARIO_ID


@pytest.fixture
def scenario_copy(scenario_dir: Path, tmp_path: Path) -> Path:
    """A writable copy with the original file names (av2 reads the log id from the map's name)."""
    return Path(shutil.copytree(scenario_dir, tmp_path / SCENARIO_ID, copy_function=shutil.copyfile))


def _check_lanes(lanes, num_lanes: int, num_steps: int) -> None:
    assert lanes.centerline.shape == (num_lanes, 20, 2)
    assert lanes.left_boundary.shape == lanes.right_boundary.shape == (num_lanes, 20, 2)
    assert np.isfinite(lanes.centerline).all()
    # the centerline runs between its boundaries
    middle = (lanes.left_boundary + lanes.right_boundary) / 2
    assert np.median(np.linalg.norm(middle - lanes.centerline, axis=-1)) < 0.5
    for links in (lanes.predecessors, lanes.successors, lanes.left_neighbor, lanes.right_neighbor):
        assert ((links == NO_LANE) | ((links >= 0) & (links < num_lanes))).all()
    assert (lanes.successors != NO_LANE).any() and (lanes.left_neighbor != NO_LANE).any()
    assert lanes.traffic_light.shape == (num_lanes, num_steps) and (lanes.traffic_light == TrafficLight.NONE).all()


def test_shared_scenario_loads_with_its_map(scenario_dir: Path):
    scene = load_av2_scenario(scenario_dir)
    agents, parquet = scene.agents, pd.read_parquet(next(scenario_dir.glob("*.parquet")))
    assert (scene.scene_id, scene.source, scene.city) == (SCENARIO_ID, "av2", "austin")
    assert (scene.num_steps, scene.current_step, scene.dt) == (110, 49, 0.1)
    assert scene.has_map and len(scene.drivable_area) == 2
    _check_lanes(scene.lanes, 71, 110)
    assert set(np.unique(scene.lanes.turn_direction)) == {
        TurnDirection.STRAIGHT,
        TurnDirection.LEFT,
        TurnDirection.RIGHT,
    }

    assert agents.focal.sum() == 1 and agents.focal[0] and agents.valid[0].all()
    assert agents.id[0] == parquet.focal_track_id.iloc[0]
    assert agents.scored.sum() == 2 and agents.scored[0]  # the focal track and the one SCORED_TRACK
    assert len(agents) == parquet.track_id.nunique() and agents.valid.sum() == len(parquet)
    focal_rows = parquet[parquet.track_id == agents.id[0]].sort_values("timestep")
    np.testing.assert_allclose(agents.position[0], focal_rows[["position_x", "position_y"]], atol=1e-3)
    np.testing.assert_allclose(agents.heading[0], focal_rows.heading, atol=1e-6)
    # the map and the tracks share a frame: the focal agent drives on a lane
    gap = np.linalg.norm(scene.lanes.centerline.reshape(-1, 2) - agents.position[0, 49], axis=-1).min()
    assert gap < 3.0


def test_shorter_horizon_keeps_the_benchmark_split_point(scenario_dir: Path):
    full, short = load_av2_scenario(scenario_dir), load_av2_scenario(scenario_dir, 20, 30)
    assert (short.num_steps, short.current_step) == (50, 19)
    np.testing.assert_array_equal(short.agents.position[0], full.agents.position[0, 30:80])


def test_every_shared_map_converts(shared_data: Path):
    paths = sorted((shared_data / "av2" / "maps").glob("log_map_archive_*.json"))
    assert len(paths) == 4
    for path in paths:
        static_map = ArgoverseStaticMap.from_json(path)
        _check_lanes(map_lanes(static_map, path, 110, 20), len(static_map.vector_lane_segments), 110)
        area = map_drivable_area(static_map, path)
        assert len(area) == len(static_map.vector_drivable_areas) > 0 and np.isfinite(area.vertices).all()


def test_turn_direction_from_heading_change():
    angle = np.linspace(0, np.pi / 2, 20)
    left = np.stack([np.sin(angle), 1 - np.cos(angle)], -1)  # a quarter circle turning counter-clockwise
    right = left * [1, -1]
    straight = np.stack([np.linspace(0, 10, 20), 0.1 * np.sin(np.linspace(0, 3, 20))], -1)
    assert turn_directions(np.stack([left, right, straight])).tolist() == [
        TurnDirection.LEFT,
        TurnDirection.RIGHT,
        TurnDirection.STRAIGHT,
    ]


def test_map_without_lanes_gives_map_free_lanes(scenario_copy: Path):
    map_path = next(scenario_copy.glob("log_map_archive_*.json"))
    data = json.loads(map_path.read_text())
    data["lane_segments"] = {}
    map_path.write_text(json.dumps(data))
    scene = load_av2_scenario(scenario_copy)
    assert len(scene.lanes) == 0 and not scene.has_map and len(scene.drivable_area) == 2


def _remove(pattern: str):
    def edit(directory: Path) -> None:
        next(directory.glob(pattern)).unlink()

    return edit


def _truncate(pattern: str):
    def edit(directory: Path) -> None:
        path = next(directory.glob(pattern))
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])

    return edit


def _nan_position(directory: Path) -> None:
    path = next(directory.glob("scenario_*.parquet"))
    frame = pd.read_parquet(path)
    frame.loc[30, "position_x"] = np.nan
    frame.to_parquet(path)


def _drop_last_step(directory: Path) -> None:
    path = next(directory.glob("scenario_*.parquet"))
    frame = pd.read_parquet(path)
    frame["num_timestamps"] = 109
    frame.to_parquet(path)


def _duplicate_state(directory: Path) -> None:
    path = next(directory.glob("scenario_*.parquet"))
    frame = pd.read_parquet(path)
    pd.concat([frame, frame.iloc[[30]]], ignore_index=True).to_parquet(path)


# (name, edit of the scenario directory, file the error names, problem, text the message names)
BAD_INPUTS = [
    ("no_parquet", _remove("scenario_*.parquet"), "scenario_*.parquet", "missing_file", "found none"),
    ("no_map", _remove("log_map_archive_*.json"), "log_map_archive_*.json", "missing_file", "found none"),
    (
        "truncated_parquet",
        _truncate("scenario_*.parquet"),
        f"scenario_{SCENARIO_ID}.parquet",
        "unreadable",
        "not a readable parquet file",
    ),
    ("truncated_map", _truncate("log_map_archive_*.json"), f"log_map_archive_{SCENARIO_ID}.json", "unreadable", "map"),
    ("nan_position", _nan_position, f"scenario_{SCENARIO_ID}.parquet", "nan_coordinates", "'position_x'"),
    ("duplicate_state", _duplicate_state, f"scenario_{SCENARIO_ID}.parquet", "duplicate_rows", "'timestep') repeat"),
    ("wrong_horizon", _drop_last_step, f"scenario_{SCENARIO_ID}.parquet", "wrong_horizon", "'num_timestamps' is 109"),
]


@pytest.mark.parametrize(("name", "edit", "file_name", "problem", "named"), BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_raises_data_error_naming_file_and_field(scenario_copy: Path, name, edit, file_name, problem, named):
    edit(scenario_copy)
    with pytest.raises(DataError) as caught:
        load_av2_scenario(scenario_copy)
    assert caught.value.problem == problem
    assert str(scenario_copy / file_name) in str(caught.value) and named in str(caught.value)


def test_observed_only_scenario_loads_unless_the_future_is_required(scenario_dir: Path, scenario_copy: Path):
    path = next(scenario_copy.glob("scenario_*.parquet"))
    frame = pd.read_parquet(path)
    observed = frame[frame.timestep < 50].copy()
    observed["end_timestamp"] = observed["start_timestamp"] + 49 * 100_000_000  # 10 Hz, in ns
    observed["num_timestamps"] = 50
    observed.to_parquet(path)
    full, scene = load_av2_scenario(scenario_dir), load_av2_scenario(scenario_copy, require_future=False)
    assert (scene.num_steps, scene.current_step) == (110, 49) and not scene.agents.valid[:, 50:].any()
    np.testing.assert_array_equal(scene.agents.position[0, :50], full.agents.position[0, :50])
    assert set(scene.agents.id[scene.agents.scored]) == set(full.agents.id[full.agents.scored])
    with pytest.raises(DataError, match=r"'num_timestamps' is 50, expected 110 .*only the test split") as caught:
        load_av2_scenario(scenario_copy)
    assert caught.value.problem == "wrong_horizon"
