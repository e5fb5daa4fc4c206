"""Argoverse 2 motion-forecasting scenarios (parquet + local map) → `Scene`s, via the official av2 API.

A scenario directory holds `scenario_<id>.parquet` (11 s at 10 Hz: 50 observed + 60 future steps,
with per-step position, heading and velocity) and `log_map_archive_<id>.json` (its local vector
map; av2 reads the log id from that file name, so it must be kept). A shorter horizon is cut out
around the benchmark's split point, as for Argoverse 1: the current step stays the benchmark's.

Lane segments become lanes resampled to `num_lane_points` points by arc length. AV2 has no
traffic-light states, so every lane is `TrafficLight.NONE`.

With `require_future=False` (the unscored test split) a scenario that holds the 50 observed
timestamps only loads too, its future steps unobserved (`valid=False`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from av2.datasets.motion_forecasting.data_schema import ObjectType, TrackCategory
from av2.datasets.motion_forecasting.scenario_serialization import load_argoverse_scenario_parquet
from av2.map.map_api import ArgoverseStaticMap

from hybrid.core.validation import check_range
from hybrid.data.errors import DataError
from hybrid.data.geometry import NUM_LANE_POINTS, resample_polylines
from hybrid.data.scene import MAX_COORDINATE, NO_LANE, Agents, AgentType, DrivableArea, Lanes, Scene, TurnDirection

AV2_NUM_OBSERVED = 50
AV2_NUM_FUTURE = 60
AV2_DT = 0.1
TURN_THRESHOLD = np.deg2rad(30.0)  # heading change along a lane beyond which it counts as a turn
# the columns av2's loader reads, those that hold one value per scenario, and the dtypes it needs
SCENARIO_COLUMNS = (
    "observed",
    "track_id",
    "object_type",
    "object_category",
    "timestep",
    "position_x",
    "position_y",
    "heading",
    "velocity_x",
    "velocity_y",
    "scenario_id",
    "start_timestamp",
    "end_timestamp",
    "num_timestamps",
    "focal_track_id",
    "city",
)
SCENARIO_CONSTANTS = ("scenario_id", "start_timestamp", "end_timestamp", "num_timestamps", "focal_track_id", "city")
DTYPE_KINDS = {"boolean": "b", "integer": "iu", "numeric": "iuf"}  # numpy dtype kinds
SCENARIO_DTYPES = {
    "observed": "boolean",
    "object_category": "integer",
    "timestep": "integer",
    "num_timestamps": "integer",
    **dict.fromkeys(("start_timestamp", "end_timestamp"), "numeric"),
    **dict.fromkeys(("position_x", "position_y", "heading", "velocity_x", "velocity_y"), "numeric"),
}
OBJECT_TYPE_VALUES = {member.value for member in ObjectType}
TRACK_CATEGORY_VALUES = {member.value for member in TrackCategory}
OBJECT_TYPES = {
    ObjectType.VEHICLE: AgentType.VEHICLE,
    ObjectType.PEDESTRIAN: AgentType.PEDESTRIAN,
    ObjectType.CYCLIST: AgentType.CYCLIST,
    ObjectType.MOTORCYCLIST: AgentType.MOTORCYCLIST,
    ObjectType.BUS: AgentType.BUS,
    ObjectType.STATIC: AgentType.STATIC,
    # objects that do not move on their own
    ObjectType.CONSTRUCTION: AgentType.STATIC,
    ObjectType.RIDERLESS_BICYCLE: AgentType.STATIC,
    ObjectType.BACKGROUND: AgentType.UNKNOWN,
    ObjectType.UNKNOWN: AgentType.UNKNOWN,
}


def load_av2_scenario(
    scenario_dir: str | Path,
    num_observed: int = AV2_NUM_OBSERVED,
    num_future: int = AV2_NUM_FUTURE,
    num_lane_points: int = NUM_LANE_POINTS,
    require_future: bool = True,
) -> Scene:
    """Parse one scenario directory; raise `DataError` naming the file and the field for bad input."""
    check_range("data.num_observed", num_observed, 1, AV2_NUM_OBSERVED)
    check_range("data.num_future", num_future, 1, AV2_NUM_FUTURE)
    scenario_dir = Path(scenario_dir)
    scenario_path = _only_file(scenario_dir, "scenario_*.parquet")
    map_path = _only_file(scenario_dir, "log_map_archive_*.json")

    check_scenario_table(read_scenario_table(scenario_path), scenario_path, require_future)
    try:
        scenario = load_argoverse_scenario_parquet(scenario_path)
    except Exception as error:  # anything the checks above did not foresee still names the file
        raise DataError(
            scenario_path, "unreadable", f"cannot read scenario ({type(error).__name__}: {error})"
        ) from None
    agents = _agents(scenario, scenario_path, num_observed, num_future)
    try:
        static_map = ArgoverseStaticMap.from_json(map_path)
    except Exception as error:  # json/key/type errors from a truncated or foreign map
        raise DataError(map_path, "unreadable", f"cannot read map ({type(error).__name__}: {error})") from None
    num_steps = num_observed + num_future
    return Scene(
        scene_id=str(scenario.scenario_id),
        source="av2",
        city=str(scenario.city_name),
        num_observed=num_observed,
        dt=AV2_DT,
        agents=agents,
        lanes=map_lanes(static_map, map_path, num_steps, num_lane_points),
        drivable_area=map_drivable_area(static_map, map_path),
        metadata={"file": str(scenario_path), "map_file": str(map_path)},
    )


def read_scenario_table(path: Path) -> pd.DataFrame:
    try:
        return pd.read_parquet(path)
    except Exception as error:  # pyarrow raises many types for a truncated or foreign file
        raise DataError(path, "unreadable", f"not a readable parquet file ({type(error).__name__}: {error})") from None


def check_scenario_table(frame: pd.DataFrame, path: Path, require_future: bool) -> None:
    """What av2's `load_argoverse_scenario_parquet` assumes without checking, checked in words.

    It reads the scenario's fields from the row labelled 0, groups states by `track_id` taking each
    track's type and category from its first row, and interpolates `num_timestamps` timestamps; a file
    that breaks one of these either fails inside it with a message that names no field, or loads wrong.
    """
    missing = [column for column in SCENARIO_COLUMNS if column not in frame.columns]
    if missing:
        raise DataError(path, "missing_column", f"columns {missing} are missing (av2 scenario schema)")
    if frame.empty:
        raise DataError(path, "empty", "the scenario table has no rows")
    if not frame.index.is_unique or 0 not in frame.index:
        raise DataError(
            path, "bad_index", "the stored row index must be unique and hold 0 (av2 reads the scenario fields at 0)"
        )
    for column, kind in SCENARIO_DTYPES.items():
        dtype = frame[column].dtype
        if getattr(dtype, "kind", "O") not in DTYPE_KINDS[kind]:
            raise DataError(path, "wrong_dtype", f"column {column!r} has dtype {dtype}, expected {kind}")
    for column in SCENARIO_CONSTANTS:
        values = frame[column].unique()
        if len(values) != 1:
            raise DataError(path, "inconsistent", f"column {column!r} holds {len(values)} values, one per scenario")
    num_timestamps = int(frame["num_timestamps"].iloc[0])
    expected = AV2_NUM_OBSERVED + AV2_NUM_FUTURE
    observed_only = not require_future and num_timestamps == AV2_NUM_OBSERVED
    if num_timestamps != expected and not observed_only:
        unscored = "" if require_future else f" or {AV2_NUM_OBSERVED} (observed only)"
        raise DataError(
            path,
            "wrong_horizon",
            f"field 'num_timestamps' is {num_timestamps}, expected {expected}{unscored} "
            f"(AV2: {AV2_NUM_OBSERVED} observed + {AV2_NUM_FUTURE} future; only the test split may lack the future)",
        )
    timestep = frame["timestep"].to_numpy()
    if timestep.min() < 0 or timestep.max() >= num_timestamps:
        raise DataError(
            path,
            "timestep_out_of_range",
            f"column 'timestep' spans [{timestep.min()}, {timestep.max()}], outside [0, {num_timestamps}) "
            "given by 'num_timestamps'",
        )
    for column, allowed in (("object_type", OBJECT_TYPE_VALUES), ("object_category", TRACK_CATEGORY_VALUES)):
        unknown = set(frame[column].unique()) - allowed
        if unknown:
            raise DataError(
                path, "unknown_type", f"column {column!r} holds {sorted(map(str, unknown))}, not av2 values"
            )
        per_track = frame.groupby("track_id")[column].nunique()
        if (per_track > 1).any():
            track = per_track.index[np.argmax(per_track.to_numpy() > 1)]
            raise DataError(path, "inconsistent", f"column {column!r} changes within track {track!r}")
    focal = frame["focal_track_id"].iloc[0]
    if not (frame["track_id"] == focal).any():
        raise DataError(path, "missing_agent", f"field 'focal_track_id' {focal!r} has no rows in column 'track_id'")


def _only_file(directory: Path, pattern: str) -> Path:
    matches = sorted(directory.glob(pattern))
    if len(matches) != 1:
        found = "none" if not matches else [m.name for m in matches]
        raise DataError(directory / pattern, "missing_file", f"expected one file matching {pattern!r}, found {found}")
    return matches[0]


def _agents(scenario, path: Path, num_observed: int, num_future: int) -> Agents:
    """Scatter the tracks' object states into dense [A, T] arrays, the focal track first."""
    first_step = AV2_NUM_OBSERVED - num_observed
    num_steps = num_observed + num_future
    tracks = sorted(scenario.tracks, key=lambda track: track.track_id != scenario.focal_track_id)
    if not tracks or tracks[0].track_id != scenario.focal_track_id:
        raise DataError(path, "missing_agent", f"field 'focal_track_id' {scenario.focal_track_id!r} has no track")

    # one flat row per object state: (track, step, x, y, heading, vx, vy)
    track_of_state = np.repeat(np.arange(len(tracks)), [len(track.object_states) for track in tracks])
    states = np.array(
        [(s.timestep, *s.position, s.heading, *s.velocity) for track in tracks for s in track.object_states],
        np.float64,
    ).reshape(-1, 6)
    for column, name in enumerate(("timestep", "position_x", "position_y", "heading", "velocity_x", "velocity_y")):
        bad = ~np.isfinite(states[:, column])
        if bad.any():
            track = tracks[track_of_state[np.argmax(bad)]].track_id
            raise DataError(path, "nan_coordinates", f"column {name!r} is not finite in track {track!r}")
    far = np.abs(states[:, 2:4]) > MAX_COORDINATE
    if far.any():
        track = tracks[track_of_state[np.argmax(far.any(axis=1))]].track_id
        raise DataError(
            path,
            "coordinate_out_of_range",
            f"a position exceeds ±{MAX_COORDINATE:g} m (float32 rounding) in track {track!r}",
        )
    step = states[:, 0].astype(np.int64) - first_step
    in_window = (step >= 0) & (step < num_steps)
    present = np.bincount(track_of_state[in_window], minlength=len(tracks)) > 0
    if not present[0]:
        raise DataError(path, "agent_too_short", f"focal track {tracks[0].track_id!r} has no state inside the horizon")
    keep = np.flatnonzero(present)
    agent_of_track = np.full(len(tracks), -1)
    agent_of_track[keep] = np.arange(len(keep))
    agent, step, states = agent_of_track[track_of_state[in_window]], step[in_window], states[in_window]
    cell = agent * num_steps + step
    unique, counts = np.unique(cell, return_counts=True)
    if (counts > 1).any():  # a later state would silently overwrite the earlier one
        repeated = int(unique[np.argmax(counts > 1)])
        track, timestep = tracks[keep[repeated // num_steps]].track_id, repeated % num_steps + first_step
        raise DataError(
            path, "duplicate_rows", f"columns ('track_id', 'timestep') repeat: track {track!r} at timestep {timestep}"
        )

    position = np.zeros((len(keep), num_steps, 2), np.float32)
    heading = np.zeros((len(keep), num_steps), np.float32)
    velocity = np.zeros((len(keep), num_steps, 2), np.float32)
    valid = np.zeros((len(keep), num_steps), bool)
    position[agent, step] = states[:, 1:3]
    heading[agent, step] = states[:, 3]
    velocity[agent, step] = states[:, 4:6]
    valid[agent, step] = True
    if not valid[0, num_observed - 1]:
        raise DataError(
            path,
            "agent_not_current",
            f"focal track {tracks[0].track_id!r} has no state at the current step {num_observed - 1}",
        )

    kept = [tracks[i] for i in keep]
    focal = np.zeros(len(kept), bool)
    focal[0] = True
    return Agents(
        id=np.array([track.track_id for track in kept], dtype=str),
        type=np.array([OBJECT_TYPES[track.object_type] for track in kept], np.int8),
        position=position,
        heading=heading,
        velocity=velocity,
        valid=valid,
        focal=focal,
        scored=focal | np.array([track.category == TrackCategory.SCORED_TRACK for track in kept]),
    )


def map_lanes(static_map: ArgoverseStaticMap, path: Path, num_steps: int, num_lane_points: int) -> Lanes:
    """All lane segments of the map as `Lanes`; a map without lanes gives the map-free `Lanes.empty`."""
    lane_ids = sorted(static_map.vector_lane_segments)
    if not lane_ids:
        return Lanes.empty(num_steps, num_lane_points)
    segments = [static_map.vector_lane_segments[lane_id] for lane_id in lane_ids]
    centerline = resample_polylines(
        [static_map.get_lane_segment_centerline(lane_id)[:, :2] for lane_id in lane_ids], num_lane_points
    )
    left = resample_polylines([segment.left_lane_boundary.xyz[:, :2] for segment in segments], num_lane_points)
    right = resample_polylines([segment.right_lane_boundary.xyz[:, :2] for segment in segments], num_lane_points)
    for name, points in (
        ("centerline", centerline),
        ("left_lane_boundary", left),
        ("right_lane_boundary", right),
    ):
        bad = ~np.isfinite(points).all(axis=(1, 2))
        if bad.any():
            lane_id = lane_ids[int(np.argmax(bad))]
            raise DataError(path, "nan_coordinates", f"lane segment {lane_id} has a non-finite {name}")
        far = (np.abs(points) > MAX_COORDINATE).any(axis=(1, 2))
        if far.any():
            lane_id = lane_ids[int(np.argmax(far))]
            raise DataError(
                path, "coordinate_out_of_range", f"lane segment {lane_id}'s {name} exceeds ±{MAX_COORDINATE:g} m"
            )

    index_of = {lane_id: i for i, lane_id in enumerate(lane_ids)}

    def linked(id_lists: list[list[int]]) -> np.ndarray:
        """Lane indices padded with NO_LANE; links to segments outside this local map are dropped."""
        indices = [[index_of[i] for i in ids if i in index_of] for ids in id_lists]
        table = np.full((len(indices), max(1, *map(len, indices))), NO_LANE, np.int32)
        for row, links in enumerate(indices):
            table[row, : len(links)] = links
        return table

    def neighbor(ids: list[int | None]) -> np.ndarray:
        return np.array([index_of.get(i, NO_LANE) for i in ids], np.int32)

    return Lanes(
        centerline=centerline,
        left_boundary=left,
        right_boundary=right,
        turn_direction=turn_directions(centerline),
        is_intersection=np.array([segment.is_intersection for segment in segments], bool),
        traffic_light=np.zeros((len(lane_ids), num_steps), np.int8),
        predecessors=linked([segment.predecessors for segment in segments]),
        successors=linked([segment.successors for segment in segments]),
        left_neighbor=neighbor([segment.left_neighbor_id for segment in segments]),
        right_neighbor=neighbor([segment.right_neighbor_id for segment in segments]),
    )


def map_drivable_area(static_map: ArgoverseStaticMap, path: Path) -> DrivableArea | None:
    polygons = [area.xyz[:, :2] for area in static_map.vector_drivable_areas.values()]
    if not polygons:
        return None
    for polygon in polygons:
        if not np.isfinite(polygon).all():
            raise DataError(path, "nan_coordinates", "field 'drivable_areas' has a non-finite vertex")
    return DrivableArea.from_polygons(polygons)


def turn_directions(centerline: np.ndarray) -> np.ndarray:
    """LEFT / RIGHT where the heading turns by more than TURN_THRESHOLD from entry to exit."""
    entry = centerline[:, 1] - centerline[:, 0]
    exit_ = centerline[:, -1] - centerline[:, -2]
    change = np.arctan2(entry[:, 0] * exit_[:, 1] - entry[:, 1] * exit_[:, 0], (entry * exit_).sum(-1))
    direction = np.full(len(centerline), TurnDirection.STRAIGHT, np.int8)
    direction[change > TURN_THRESHOLD] = TurnDirection.LEFT
    direction[change < -TURN_THRESHOLD] = TurnDirection.RIGHT
    return direction
