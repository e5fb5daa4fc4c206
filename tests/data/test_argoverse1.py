"""Argoverse 1 CSV loader: every shared real file, the kinematics, and each kind of bad input."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hybrid.core.validation import ConfigError
from hybrid.data.argoverse1 import kinematics_from_positions, load_av1_csv
from hybrid.data.errors import DataError
from hybrid.data.scene import AgentType
from tests.av1_files import write_test_obs


@pytest.mark.parametrize(("folder", "count"), [("forecasting_sample", 5), ("real_dev", 491)])
def test_every_shared_file_loads_map_free_with_one_full_focal_track(shared_data: Path, folder: str, count: int):
    files = sorted((shared_data / "av1" / folder).glob("*.csv"))
    assert len(files) == count
    for path in files:
        scene = load_av1_csv(path)
        agents = scene.agents
        assert (scene.source, scene.num_steps, scene.current_step, scene.dt) == ("av1", 50, 19, 0.1), path
        assert not scene.has_map and len(scene.lanes) == 0 and scene.drivable_area is None, path
        assert agents.focal.sum() == 1 and agents.focal[0] and agents.valid[0].all(), path
        assert np.array_equal(agents.scored, agents.focal), path
        assert agents.type[0] == AgentType.VEHICLE, path
        assert np.isfinite(agents.position).all() and agents.valid.any(axis=1).all(), path
        assert not agents.position[~agents.valid].any() and not agents.velocity[~agents.valid].any(), path


def test_positions_match_the_csv_rows(shared_data: Path):
    path = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[0]
    frame = pd.read_csv(path)
    scene = load_av1_csv(path)
    agent_rows = frame[frame.OBJECT_TYPE == "AGENT"].sort_values("TIMESTAMP")
    np.testing.assert_allclose(scene.agents.position[0], agent_rows[["X", "Y"]].to_numpy(), atol=1e-3)
    assert scene.agents.id[0] == agent_rows.TRACK_ID.iloc[0]
    assert len(scene.agents) == frame.TRACK_ID.nunique()


def test_shorter_horizon_keeps_the_benchmark_split_point(shared_data: Path):
    path = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[0]
    full = load_av1_csv(path)
    short = load_av1_csv(path, num_observed=5, num_future=10)
    assert (short.num_steps, short.current_step) == (15, 4)
    np.testing.assert_array_equal(short.agents.position[0], full.agents.position[0, 15:30])
    with pytest.raises(ConfigError, match=r"data\.num_future"):
        load_av1_csv(path, num_observed=20, num_future=31)


def test_kinematics_use_real_time_gaps_and_carry_heading_when_stopped():
    times = np.arange(6) * 0.1
    # agent 0 drives north at 2 m/s with a hole at step 2, then stops; agent 1 creeps east slowly
    position = np.zeros((2, 6, 2))
    position[0, :, 1] = [0.0, 0.2, 0.0, 0.6, 0.6, 0.6]
    position[1, :, 0] = np.arange(6) * 0.01
    valid = np.ones((2, 6), bool)
    valid[0, 2] = False
    velocity, heading = kinematics_from_positions(position, valid, times)
    np.testing.assert_allclose(velocity[0, :, 1], [2.0, 2.0, 0.0, 2.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(heading[0], [np.pi / 2, np.pi / 2, 0.0, np.pi / 2, np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(heading[1], 0.0, atol=1e-9)  # never fast: overall displacement, east
    np.testing.assert_allclose(velocity[1, :, 0], 0.1, atol=1e-9)


def test_data_error_survives_pickling_for_worker_processes(tmp_path: Path):
    error = pickle.loads(pickle.dumps(DataError(tmp_path / "x.csv", "nan_coordinates", "column 'X' has nan")))
    assert (error.path, error.problem, str(error)) == (
        tmp_path / "x.csv",
        "nan_coordinates",
        f"bad input {tmp_path / 'x.csv'}: column 'X' has nan",
    )


def _frame(shared_data: Path) -> pd.DataFrame:
    path = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[0]
    return pd.read_csv(path, dtype=str)


def _with(frame: pd.DataFrame, row: int, column: str, value: str) -> pd.DataFrame:
    frame = frame.copy()
    frame.loc[row, column] = value
    return frame


def _single_agent_point(frame: pd.DataFrame) -> pd.DataFrame:
    agent = frame.index[frame.OBJECT_TYPE == "AGENT"]
    return frame.drop(agent[1:])


def _extra_field(text: str) -> str:
    lines = text.splitlines()
    lines[5] += ",one field too many"
    return "\n".join(lines) + "\n"


def _drop_last_timestamp(frame: pd.DataFrame) -> pd.DataFrame:
    times = frame.TIMESTAMP.astype(float)
    return frame[times < times.max()]


# (name, edit of the parsed table or None, edit of the CSV text or None, problem, text the message names)
BAD_INPUTS = [
    (
        "nan",
        lambda f: _with(f, 15, "X", "nan"),
        None,
        "nan_coordinates",
        "column 'X' is not a finite number (nan) at line 17",
    ),
    (
        "inf",
        lambda f: _with(f, 3, "Y", "inf"),
        None,
        "nan_coordinates",
        "column 'Y' is not a finite number (inf) at line 5",
    ),
    ("text", lambda f: _with(f, 3, "Y", "north"), None, "nan_coordinates", "column 'Y' is not a finite number (north)"),
    ("missing_column", lambda f: f.drop(columns="Y"), None, "missing_column", "['Y']"),
    ("unknown_type", lambda f: _with(f, 2, "OBJECT_TYPE", "TRUCK"), None, "unknown_object_type", "'TRUCK'"),
    ("no_agent", lambda f: f.replace({"OBJECT_TYPE": {"AGENT": "OTHERS"}}), None, "missing_agent", "'AGENT'"),
    ("duplicate", lambda f: pd.concat([f, f.iloc[[7]]]), None, "duplicate_rows", "'TRACK_ID', 'TIMESTAMP'"),
    ("agent_one_point", _single_agent_point, None, "agent_too_short", "1 valid point"),
    ("short_file", _drop_last_timestamp, None, "wrong_horizon", "49 distinct"),
    ("empty_city", lambda f: _with(f, 4, "CITY_NAME", ""), None, "missing_value", "column 'CITY_NAME'"),
    ("empty_file", None, lambda text: "", "unreadable", "EmptyDataError"),
    ("header_only", None, lambda text: text.splitlines()[0] + "\n", "empty", "no rows"),
    ("extra_field", None, _extra_field, "unreadable", "ParserError"),
    # cut inside row 10, after its OBJECT_TYPE: X and Y of the last row are empty
    ("truncated", None, lambda text: "\n".join(text.splitlines()[:11]) + "\n1,a,AV,", "nan_coordinates", "'X'"),
]


@pytest.mark.parametrize(
    ("name", "edit_table", "edit_text", "problem", "named"), BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS]
)
def test_bad_input_raises_data_error_naming_file_and_field(
    shared_data: Path, tmp_path: Path, name, edit_table, edit_text, problem, named
):
    path = tmp_path / f"{name}.csv"
    frame = _frame(shared_data)
    if edit_table is not None:
        edit_table(frame).to_csv(path, index=False)
    else:
        path.write_text(edit_text(frame.to_csv(index=False)))
    with pytest.raises(DataError) as caught:
        load_av1_csv(path)
    assert caught.value.problem == problem
    assert str(path) in str(caught.value) and named in str(caught.value)


def test_missing_file_names_the_file(tmp_path: Path):
    with pytest.raises(DataError, match="does not exist") as caught:
        load_av1_csv(tmp_path / "absent.csv")
    assert caught.value.problem == "missing_file" and str(tmp_path / "absent.csv") in str(caught.value)


def test_observed_only_test_obs_file_loads_unless_the_future_is_required(shared_data: Path, tmp_path: Path):
    source = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[0]
    path = write_test_obs(source, tmp_path / source.name)
    full, observed = load_av1_csv(source), load_av1_csv(path, require_future=False)
    assert (observed.num_steps, observed.current_step, observed.scene_id) == (50, 19, full.scene_id)
    assert not observed.agents.valid[:, 20:].any() and observed.agents.valid[0, :20].all()
    np.testing.assert_array_equal(observed.agents.position[0, :20], full.agents.position[0, :20])
    np.testing.assert_allclose(observed.agents.velocity[0, :20], full.agents.velocity[0, :20], atol=1e-5)
    with pytest.raises(DataError, match=r"20 distinct timestamps, expected 50 .*only the test split") as caught:
        load_av1_csv(path)
    assert caught.value.problem == "wrong_horizon" and str(path) in str(caught.value)
