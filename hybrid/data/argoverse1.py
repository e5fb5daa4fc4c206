"""Argoverse 1 motion-forecasting CSVs → map-free `Scene`s.

A sequence file holds 5 s at 10 Hz: 50 timestamps, the first 20 observed, the last 30 future.
Rows are (TIMESTAMP, TRACK_ID, OBJECT_TYPE, X, Y, CITY_NAME); OBJECT_TYPE is AGENT (the one
focal, scored track), AV (the ego car) or OTHERS. The file is scattered into dense [A, T] arrays
in one vectorised pass, so a few hundred files load in seconds.

A shorter horizon than 20 + 30 is cut out around the benchmark's split point: the window keeps
the last `num_observed` observed steps and the first `num_future` future steps, so the current
step stays the benchmark's step 19 and the ground truth stays the benchmark's future.

The released `test_obs` files hold the 20 observed steps only. With `require_future=False` they
load with the future steps unobserved (`valid=False`), at the nominal 10 Hz; a split that is
scored keeps `require_future=True`, so there such a file is a `wrong_horizon` error.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from hybrid.core.validation import check_range
from hybrid.data.errors import DataError
from hybrid.data.scene import MAX_COORDINATE, Agents, AgentType, Lanes, Scene

AV1_NUM_OBSERVED = 20
AV1_NUM_FUTURE = 30
AV1_DT = 0.1
COLUMNS = ("TIMESTAMP", "TRACK_ID", "OBJECT_TYPE", "X", "Y", "CITY_NAME")
# AV1 types only the AGENT and the AV; OTHERS are untyped tracker objects
OBJECT_TYPES = {"AGENT": AgentType.VEHICLE, "AV": AgentType.VEHICLE, "OTHERS": AgentType.UNKNOWN}
# below this speed the tracker's jitter (a few cm per step) decides the direction of a displacement
MIN_HEADING_SPEED = 0.5  # m/s


def load_av1_csv(
    path: str | Path,
    num_observed: int = AV1_NUM_OBSERVED,
    num_future: int = AV1_NUM_FUTURE,
    require_future: bool = True,
) -> Scene:
    """Parse one AV1 sequence; raise `DataError` naming the file and the column for bad input."""
    check_range("data.num_observed", num_observed, 1, AV1_NUM_OBSERVED)
    check_range("data.num_future", num_future, 1, AV1_NUM_FUTURE)
    path = Path(path)
    rows = _read_rows(path, require_future)

    first_step = AV1_NUM_OBSERVED - num_observed
    num_steps = num_observed + num_future
    step = rows.step - first_step
    in_window = (step >= 0) & (step < num_steps)
    track, step = rows.track[in_window], step[in_window]
    is_agent_row = rows.object_type[in_window] == "AGENT"

    # one agent per track seen inside the window, the AGENT first, then by first appearance
    num_tracks = len(rows.track_ids)
    present = np.bincount(track, minlength=num_tracks) > 0
    is_agent = np.bincount(track[is_agent_row], minlength=num_tracks) > 0
    order = np.concatenate([np.flatnonzero(is_agent), np.flatnonzero(present & ~is_agent)])
    agent_of_track = np.full(num_tracks, -1)
    agent_of_track[order] = np.arange(len(order))
    agent = agent_of_track[track]

    position = np.zeros((len(order), num_steps, 2), np.float64)
    valid = np.zeros((len(order), num_steps), bool)
    position[agent, step] = rows.xy[in_window]
    valid[agent, step] = True
    agent_id = str(rows.track_ids[order[0]]) if is_agent.any() else ""
    _check_agent(path, valid, num_observed, agent_id)

    timestamps = rows.timestamps
    if len(timestamps) == AV1_NUM_OBSERVED:  # observed only (test_obs): the future at the nominal rate
        timestamps = np.concatenate([timestamps, timestamps[-1] + AV1_DT * np.arange(1, AV1_NUM_FUTURE + 1)])
    times = timestamps[first_step : first_step + num_steps]
    velocity, heading = kinematics_from_positions(position, valid, times - times[0])
    ids = np.asarray(rows.track_ids[order], dtype=str)
    focal = np.zeros(len(order), bool)
    focal[0] = True
    agents = Agents(
        id=ids,
        type=np.array([OBJECT_TYPES[t] for t in rows.track_type[order]], np.int8),
        position=position.astype(np.float32),
        heading=heading.astype(np.float32),
        velocity=velocity.astype(np.float32),
        valid=valid,
        focal=focal,
        scored=focal.copy(),  # the AV1 benchmark scores the AGENT only
    )
    return Scene(
        scene_id=path.stem,
        source="av1",
        city=rows.city,
        num_observed=num_observed,
        dt=AV1_DT,
        agents=agents,
        lanes=Lanes.empty(num_steps),
        drivable_area=None,
        # single-point tracks have no motion to difference: velocity 0, heading 0
        metadata={"file": str(path), "single_point_track_ids": ids[valid.sum(axis=1) == 1].tolist()},
    )


def kinematics_from_positions(
    position: np.ndarray, valid: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity [A, T, 2] and heading [A, T] from finite differences of the valid positions.

    Each valid step differences against the previous valid step (the next one for a track's
    first step), dividing by the real time gap, so tracks with holes keep correct speeds.
    Headings come from steps faster than MIN_HEADING_SPEED and are carried over slower steps;
    a track that is never that fast takes the direction of its overall displacement.
    """
    num_agents, num_steps = valid.shape
    steps = np.arange(num_steps)
    last_valid = np.maximum.accumulate(np.where(valid, steps, -1), axis=1)
    next_valid = np.minimum.accumulate(np.where(valid, steps, num_steps)[:, ::-1], axis=1)[:, ::-1]
    previous = np.concatenate([np.full((num_agents, 1), -1), last_valid[:, :-1]], axis=1)
    following = np.concatenate([next_valid[:, 1:], np.full((num_agents, 1), num_steps)], axis=1)

    use_previous = previous >= 0
    other = np.where(use_previous, previous, np.minimum(following, num_steps - 1))
    has_other = valid & (use_previous | (following < num_steps))
    displacement = position - np.take_along_axis(position, other[..., None], axis=1)
    elapsed = times[steps][None, :] - times[other]
    rate = np.where(has_other, 1.0 / np.where(elapsed == 0, 1.0, elapsed), 0.0)
    velocity = displacement * rate[..., None]

    speed = np.linalg.norm(velocity, axis=-1)
    reliable = valid & (speed >= MIN_HEADING_SPEED)
    raw_heading = np.arctan2(velocity[..., 1], velocity[..., 0])
    carried = np.maximum.accumulate(np.where(reliable, steps, -1), axis=1)
    first_reliable = np.argmax(reliable, axis=1)
    carried = np.where(carried < 0, first_reliable[:, None], carried)
    heading = np.take_along_axis(raw_heading, carried, axis=1)

    first = np.argmax(valid, axis=1)
    last = num_steps - 1 - np.argmax(valid[:, ::-1], axis=1)
    rows = np.arange(num_agents)
    overall = position[rows, last] - position[rows, first]
    overall_heading = np.arctan2(overall[:, 1], overall[:, 0])
    heading = np.where(reliable.any(axis=1)[:, None], heading, overall_heading[:, None])
    return velocity * valid[..., None], heading * valid


class _Rows(NamedTuple):
    """The checked rows of one file as numpy arrays, with tracks and timestamps factorised."""

    timestamps: np.ndarray  # [50] (or [20] observed only) sorted distinct timestamps, seconds
    step: np.ndarray  # [R] index of each row's timestamp
    track: np.ndarray  # [R] index of each row's track into track_ids
    track_ids: np.ndarray  # [N] str, in order of first appearance
    track_type: np.ndarray  # [N] OBJECT_TYPE of each track
    object_type: np.ndarray  # [R]
    xy: np.ndarray  # [R, 2] float64
    city: str


def _read_rows(path: Path, require_future: bool) -> _Rows:
    """Read the CSV and reject anything the scatter in `load_av1_csv` would silently get wrong."""
    if not path.is_file():
        raise DataError(path, "missing_file", "file does not exist")
    try:
        frame = pd.read_csv(path, dtype={"TRACK_ID": object, "OBJECT_TYPE": object, "CITY_NAME": object})
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as error:
        raise DataError(path, "unreadable", f"cannot parse CSV ({type(error).__name__}: {error})") from None
    missing = [column for column in COLUMNS if column not in frame.columns]
    if missing:
        raise DataError(path, "missing_column", f"missing column(s) {missing}; found {list(frame.columns)}")
    if frame.empty:
        raise DataError(path, "empty", "the file has a header but no rows")

    def fail(problem: str, row_mask: np.ndarray, what: str) -> None:
        row = int(np.argmax(row_mask))
        raise DataError(path, problem, f"{what} at line {row + 2}: {frame.iloc[row].to_dict()}")

    numbers = {}
    for column in ("TIMESTAMP", "X", "Y"):
        numbers[column] = pd.to_numeric(frame[column], errors="coerce").to_numpy(np.float64)
        bad = ~np.isfinite(numbers[column])
        if bad.any():
            raw = frame[column].iloc[int(np.argmax(bad))]
            fail("nan_coordinates", bad, f"column '{column}' is not a finite number ({raw})")
    for column in ("X", "Y"):
        far = np.abs(numbers[column]) > MAX_COORDINATE
        if far.any():
            fail("coordinate_out_of_range", far, f"column '{column}' exceeds ±{MAX_COORDINATE:g} m (float32 rounding)")
    for column in ("TRACK_ID", "OBJECT_TYPE", "CITY_NAME"):
        empty = frame[column].isna().to_numpy()
        if empty.any():
            fail("missing_value", empty, f"column '{column}' is empty")

    object_type = frame["OBJECT_TYPE"].to_numpy()
    type_code, type_names = pd.factorize(object_type)
    unknown = ~np.isin(type_names, list(OBJECT_TYPES))
    if unknown.any():
        fail(
            "unknown_object_type",
            unknown[type_code],
            f"column 'OBJECT_TYPE' has unknown value {type_names[np.argmax(unknown)]!r} "
            f"(expected one of {list(OBJECT_TYPES)})",
        )

    timestamps, step = np.unique(numbers["TIMESTAMP"], return_inverse=True)
    expected = AV1_NUM_OBSERVED + AV1_NUM_FUTURE
    observed_only = not require_future and len(timestamps) == AV1_NUM_OBSERVED
    if len(timestamps) != expected and not observed_only:
        unscored = "" if require_future else f" or {AV1_NUM_OBSERVED} (observed only)"
        raise DataError(
            path,
            "wrong_horizon",
            f"column 'TIMESTAMP' has {len(timestamps)} distinct timestamps, expected {expected}{unscored} "
            f"(AV1: {AV1_NUM_OBSERVED} observed + {AV1_NUM_FUTURE} future; only the test split may lack the future)",
        )
    track, track_ids = pd.factorize(frame["TRACK_ID"].to_numpy())
    _, first_rows = np.unique(track * expected + step, return_index=True)
    duplicate = np.ones(len(frame), bool)
    duplicate[first_rows] = False
    if duplicate.any():
        fail("duplicate_rows", duplicate, "columns ('TRACK_ID', 'TIMESTAMP') repeat an earlier row")

    track_type_code = np.full(len(track_ids), -1)
    track_type_code[track] = type_code
    inconsistent = track_type_code[track] != type_code
    if inconsistent.any():
        fail("inconsistent_type", inconsistent, "column 'OBJECT_TYPE' changes along a track")
    track_type = type_names[track_type_code]
    num_agent_tracks = int(np.sum(track_type == "AGENT"))
    if num_agent_tracks != 1:
        raise DataError(
            path,
            "missing_agent" if num_agent_tracks == 0 else "multiple_agents",
            f"column 'OBJECT_TYPE' must mark exactly one track 'AGENT', found {num_agent_tracks}",
        )
    cities = pd.unique(frame["CITY_NAME"].to_numpy())
    if len(cities) != 1:
        raise DataError(path, "mixed_cities", f"column 'CITY_NAME' has several values {list(cities)}")
    return _Rows(
        timestamps=timestamps,
        step=step,
        track=track,
        track_ids=np.asarray(track_ids),
        track_type=track_type,
        object_type=object_type,
        xy=np.stack([numbers["X"], numbers["Y"]], axis=1),
        city=str(cities[0]),
    )


def _check_agent(path: Path, valid: np.ndarray, num_observed: int, agent_id: str) -> None:
    """The focal AGENT must be observed at the current step and have a motion to learn from."""
    if not agent_id:
        raise DataError(path, "agent_too_short", "the AGENT track has no point inside the horizon")
    count = int(valid[0].sum())
    if count < 2:
        raise DataError(
            path,
            "agent_too_short",
            f"AGENT track {agent_id!r} has {count} valid point(s); at least 2 are needed",
        )
    if not valid[0, num_observed - 1]:
        raise DataError(
            path,
            "agent_not_current",
            f"AGENT track {agent_id!r} has no row at the current step {num_observed - 1} of the horizon",
        )
