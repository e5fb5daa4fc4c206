"""Bad input, tried systematically: every loader gets corrupted copies of real files.

Each corrupted file must either raise `DataError` naming the file, or load into a valid Scene on
which the baselines give finite metrics and which differs from the uncorrupted file's Scene only as its
corruption allows (`HARMLESS`): a corruption that loads without a declared, checked effect fails, so a loader
cannot accept damaged data by returning some valid-looking scene. Any other exception, or a NaN, fails.
"""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import tempfile
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid.data.argoverse1 import COLUMNS, load_av1_csv
from hybrid.data.argoverse2 import load_av2_scenario
from hybrid.data.cache import MANIFEST_NAME, read_cache
from hybrid.data.config import DataConfig
from hybrid.data.errors import DataError
from hybrid.data.scene import AgentType, Scene
from hybrid.data.sources import load_splits
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate
from tests.cli import train_command, train_env

AV1_FILE = "av1/forecasting_sample/2645.csv"
AV2_ID = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"
FUZZ = settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)
OUTCOMES: Counter = Counter()  # (loader, outcome) over every example, printed at the end of the module


@pytest.fixture(scope="module", autouse=True)
def report_outcomes() -> Iterator[None]:
    yield
    print("\nfuzzed inputs by outcome:", dict(sorted(OUTCOMES.items())))


def check_scene(scene: Scene) -> None:
    """What every consumer relies on: consistent shapes, finite values, the focal agent observed now."""
    agents, num_agents, num_steps = scene.agents, len(scene.agents), scene.num_steps
    assert agents.position.shape == (num_agents, num_steps, 2) and agents.velocity.shape == agents.position.shape
    assert agents.heading.shape == agents.valid.shape == (num_agents, num_steps)
    for name in ("position", "velocity", "heading"):
        assert np.isfinite(getattr(agents, name)).all(), name
    assert set(np.unique(agents.type)) <= {int(t) for t in AgentType}
    assert agents.focal.sum() == 1 and agents.valid[agents.focal, scene.current_step].all()
    assert np.isfinite(scene.lanes.centerline).all()
    assert np.isfinite(scene.lanes.left_boundary).all() and np.isfinite(scene.lanes.right_boundary).all()


def same_agents(scene: Scene, reference: Scene, fewer_valid: bool = False) -> None:
    """The agents of the uncorrupted file, unchanged. With `fewer_valid`, a non-focal track may have lost
    steps (its kept positions unchanged) or, left with one point, be dropped and listed in the scene's
    `single_point_track_ids` (counted, not silent)."""
    agents, ref = scene.agents, reference.agents
    row_of = {agent_id: row for row, agent_id in enumerate(ref.id)}
    dropped = set(ref.id) - set(agents.id)
    assert set(agents.id) <= set(ref.id)
    if fewer_valid:
        assert dropped <= set(scene.metadata.get("single_point_track_ids", [])), dropped
    else:
        assert not dropped, dropped
    rows = np.array([row_of[agent_id] for agent_id in agents.id])
    assert (agents.type == ref.type[rows]).all() and (agents.focal == ref.focal[rows]).all()
    ref_valid = ref.valid[rows]
    if fewer_valid:
        assert not (agents.valid & ~ref_valid).any() and (agents.valid[agents.focal] == ref_valid[agents.focal]).all()
    else:
        assert (agents.valid == ref_valid).all()
    valid = agents.valid
    np.testing.assert_array_equal(agents.position[valid], ref.position[rows][valid])
    intact = (agents.valid == ref_valid).all(axis=1)  # headings are derived from neighbouring steps
    np.testing.assert_array_equal(agents.heading[intact][valid[intact]], ref.heading[rows][intact][valid[intact]])


def same_lanes(scene: Scene, reference: Scene) -> None:
    np.testing.assert_array_equal(scene.lanes.centerline, reference.lanes.centerline)
    np.testing.assert_array_equal(scene.lanes.left_boundary, reference.lanes.left_boundary)


def fewer_lanes(scene: Scene, reference: Scene) -> None:
    """Lanes dropped (a lane or the whole map), never altered: every kept centerline is one of the reference's."""
    assert len(scene.lanes) < len(reference.lanes)
    kept = {line.tobytes() for line in reference.lanes.centerline}
    assert all(line.tobytes() in kept for line in scene.lanes.centerline)


def one_lane_collapsed(scene: Scene, reference: Scene) -> None:
    """A lane reduced to one point stays, as that point (every resampled point equal); the others unchanged."""
    assert len(scene.lanes) == len(reference.lanes)
    changed = np.flatnonzero((scene.lanes.centerline != reference.lanes.centerline).any(axis=(1, 2)))
    assert changed.size <= 1, changed
    for lane in changed:
        assert (scene.lanes.centerline[lane] == scene.lanes.centerline[lane, :1]).all()


# what a corruption may do to the Scene when its file still loads; any other corruption must raise DataError
HARMLESS: dict[str, Callable[[Scene, Scene], None]] = {
    "unsorted": lambda scene, ref: (same_agents(scene, ref), same_lanes(scene, ref)),
    "one_point_track": lambda scene, ref: (same_agents(scene, ref, fewer_valid=True), same_lanes(scene, ref)),
    "no_drivable_area": lambda scene, ref: (same_agents(scene, ref), same_lanes(scene, ref)),
    "dangling_links": lambda scene, ref: (same_agents(scene, ref), same_lanes(scene, ref)),
    "nan_lane": lambda scene, ref: (same_agents(scene, ref), same_lanes(scene, ref)),
    "lane_missing_key": lambda scene, ref: (same_agents(scene, ref), same_lanes(scene, ref)),
    "no_lanes": lambda scene, ref: (same_agents(scene, ref), fewer_lanes(scene, ref)),
    "no_map": lambda scene, ref: (same_agents(scene, ref), fewer_lanes(scene, ref)),
    "one_point_lane": lambda scene, ref: (same_agents(scene, ref), one_lane_collapsed(scene, ref)),
}


def check_outcome(
    loader: str, load: Callable[[], Scene], item: Path, reference: Scene, mutations: list[str] | None = None
) -> None:
    """DataError naming `item` (or a file inside it), or a valid Scene with finite baseline metrics whose
    difference from `reference` each of its `mutations` declares (`HARMLESS`; checked one at a time)."""
    try:
        scene = load()
    except DataError as error:
        assert error.path == item or item in error.path.parents, (error.path, item)
        assert str(error.path) in str(error)
        OUTCOMES[(loader, f"DataError:{error.problem}")] += 1
        return
    check_scene(scene)
    undeclared = [name for name in mutations or [] if name not in HARMLESS]
    assert not undeclared, f"{undeclared} loaded without an error: no declared harmless effect"
    if mutations is not None and len(mutations) == 1:
        HARMLESS[mutations[0]](scene, reference)
    elif mutations:  # combined: what every one of them keeps, the agents' recorded states
        same_agents(scene, reference, fewer_valid="one_point_track" in mutations)
    scenes = [reference, scene]  # the reference keeps a scored focal agent when the mutation removed it
    for predictor in (ConstantVelocityPredictor(), LaneFollowingPredictor()):
        metrics = evaluate(predictor.predict(scenes), scenes, EvalConfig())
        assert metrics and all(np.isfinite(v) for v in metrics.values()), (type(predictor).__name__, metrics)
    OUTCOMES[(loader, "loaded")] += 1


def scratch_dir() -> Path:
    """A fresh directory per example (hypothesis runs many examples per test call)."""
    return Path(tempfile.mkdtemp(prefix="fuzz-"))


def pick(rng: np.random.Generator, values) -> object:
    values = list(values)
    return values[int(rng.integers(len(values)))]


def bad_number(rng: np.random.Generator) -> float:
    return pick(rng, [np.nan, np.inf, -np.inf])


# ---- Argoverse 1 CSVs --------------------------------------------------------------------------
def _av1_frame_mutation(name: str, frame: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    tracks, types, times = frame["TRACK_ID"], frame["OBJECT_TYPE"], frame["TIMESTAMP"]
    track = pick(rng, tracks.dropna().unique())
    agent = tracks[types == "AGENT"].iloc[0] if (types == "AGENT").any() else track
    if name == "nan_coordinate":
        frame.loc[frame.index[rng.integers(len(frame))], pick(rng, ["X", "Y"])] = bad_number(rng)
    elif name == "text_coordinate":
        frame["X"] = frame["X"].astype(object)
        frame.loc[frame.index[rng.integers(len(frame))], "X"] = "north"
    elif name == "one_point_track":
        rows = np.flatnonzero(tracks == pick(rng, [track, agent]))
        frame = frame.drop(index=frame.index[np.delete(rows, rng.integers(len(rows)))])
    elif name == "duplicate_rows":
        frame = pd.concat([frame, frame.sample(int(rng.integers(1, 5)), random_state=int(rng.integers(1 << 31)))])
    elif name == "duplicate_timestamp":  # one row takes the timestamp of another row of its track
        rows = np.flatnonzero(tracks == agent)
        if len(rows) > 1:
            frame.loc[frame.index[rows[1]], "TIMESTAMP"] = times.iloc[rows[0]]
    elif name == "unsorted":
        frame = frame.sample(frac=1.0, random_state=int(rng.integers(1 << 31)))
    elif name == "unknown_type":
        frame.loc[tracks == pick(rng, [track, agent]), "OBJECT_TYPE"] = "SPACESHIP"
    elif name == "huge_coordinates":
        frame[["X", "Y"]] = frame[["X", "Y"]] + pick(rng, [1e7, -1e7])
    elif name == "missing_timestamps":
        frame = frame[times != pick(rng, np.unique(times))]
    elif name == "agent_gap_now":
        now = np.unique(times)[min(19, times.nunique() - 1)]
        frame = frame[~((tracks == agent) & (times == now))]
    elif name == "no_agent":
        frame.loc[types == "AGENT", "OBJECT_TYPE"] = "OTHERS"
    elif name == "empty_track_id":
        frame.loc[frame.index[rng.integers(len(frame))], "TRACK_ID"] = None
    elif name == "drop_column":
        frame = frame.drop(columns=[pick(rng, COLUMNS)])
    elif name == "rename_column":
        column = pick(rng, COLUMNS)
        frame = frame.rename(columns={column: column.lower()})
    return frame


# in the order they are applied: the ones that change column types or remove columns come last
AV1_FRAME_MUTATIONS = (
    "nan_coordinate",
    "one_point_track",
    "duplicate_rows",
    "duplicate_timestamp",
    "unsorted",
    "unknown_type",
    "huge_coordinates",
    "missing_timestamps",
    "agent_gap_now",
    "no_agent",
    "empty_track_id",
    "text_coordinate",
    "drop_column",
    "rename_column",
)
AV1_BYTE_MUTATIONS = ("truncated", "empty", "header_only", "garbage")


def _av1_bytes(name: str, data: bytes, rng: np.random.Generator) -> bytes:
    if name == "truncated":  # inside a row: a cut at a row boundary leaves a well-formed file with fewer rows
        cut = int(rng.integers(0, max(len(data), 1)))
        row_start = data.rfind(b"\n", 0, cut) + 1
        row_end = data.find(b"\n", row_start)
        last_comma = data.rfind(b",", row_start, len(data) if row_end < 0 else row_end)
        if last_comma > row_start:  # the cut row loses its last field at least
            cut = int(rng.integers(row_start + 1, last_comma + 1))
        return data[:cut]
    if name == "empty":
        return b""
    if name == "header_only":
        return data.split(b"\n", 1)[0] + b"\n"
    return rng.bytes(int(rng.integers(1, 4000)))


@pytest.fixture(scope="module")
def av1_source(shared_data: Path) -> tuple[pd.DataFrame, Scene]:
    path = shared_data / AV1_FILE
    return pd.read_csv(path, dtype={"TRACK_ID": object, "OBJECT_TYPE": object, "CITY_NAME": object}), load_av1_csv(path)


def _write_av1(frame: pd.DataFrame, mutations: list[str], seed: int) -> Path:
    rng = np.random.default_rng(seed)
    frame = frame.copy()
    for name in sorted(set(mutations) & set(AV1_FRAME_MUTATIONS), key=AV1_FRAME_MUTATIONS.index):
        frame = _av1_frame_mutation(name, frame, rng)
        if name in ("drop_column", "rename_column"):  # nothing after it finds its columns
            break
    data = frame.to_csv(index=False).encode()
    for name in mutations:
        if name in AV1_BYTE_MUTATIONS:
            data = _av1_bytes(name, data, rng)
    path = scratch_dir() / "sequence.csv"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("mutation", AV1_FRAME_MUTATIONS + AV1_BYTE_MUTATIONS)
@FUZZ
@given(seed=st.integers(0, 2**32 - 1))
def test_av1_single_corruption(av1_source, mutation: str, seed: int):
    frame, reference = av1_source
    path = _write_av1(frame, [mutation], seed)
    check_outcome("av1", lambda: load_av1_csv(path), path, reference, [mutation])


@settings(FUZZ, max_examples=40)
@given(
    mutations=st.lists(st.sampled_from(AV1_FRAME_MUTATIONS + AV1_BYTE_MUTATIONS), min_size=2, max_size=4),
    seed=st.integers(0, 2**32 - 1),
)
def test_av1_combined_corruptions(av1_source, mutations: list[str], seed: int):
    frame, reference = av1_source
    path = _write_av1(frame, mutations, seed)
    check_outcome("av1", lambda: load_av1_csv(path), path, reference, mutations)


# ---- Argoverse 2 scenarios (parquet + map json) --------------------------------------------------
def _av2_frame_mutation(name: str, frame: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    tracks = frame["track_id"]
    focal = frame["focal_track_id"].iloc[0]
    track = pick(rng, tracks.unique())
    if name == "nan_state":
        column = pick(rng, ["position_x", "position_y", "heading", "velocity_x", "velocity_y"])
        frame.loc[frame.index[rng.integers(len(frame))], column] = bad_number(rng)
    elif name == "one_point_track":
        rows = np.flatnonzero(tracks == pick(rng, [track, focal]))
        if len(rows):
            frame = frame.drop(index=frame.index[np.delete(rows, rng.integers(len(rows)))])
    elif name == "duplicate_rows":
        frame = pd.concat([frame, frame.sample(int(rng.integers(1, 5)), random_state=int(rng.integers(1 << 31)))])
    elif name == "duplicate_timestep":
        rows = np.flatnonzero(tracks == pick(rng, [track, focal]))
        if len(rows) > 1:
            frame.loc[frame.index[rows[1]], "timestep"] = frame["timestep"].iloc[rows[0]]
    elif name == "unsorted":
        frame = frame.sample(frac=1.0, random_state=int(rng.integers(1 << 31)))
    elif name == "unknown_type":
        frame.loc[tracks == pick(rng, [track, focal]), "object_type"] = "spaceship"
    elif name == "huge_coordinates":
        frame[["position_x", "position_y"]] += pick(rng, [1e7, -1e7])
    elif name == "timestep_out_of_range":
        frame.loc[frame.index[rng.integers(len(frame))], "timestep"] = pick(rng, [-5, 110, 10**9])
    elif name == "wrong_num_timestamps":
        frame["num_timestamps"] = pick(rng, [0, 91, 111])
    elif name == "float_timestep":
        frame["timestep"] = frame["timestep"].astype(float)
    elif name == "text_num_timestamps":
        frame["num_timestamps"] = frame["num_timestamps"].astype(str)
    elif name == "two_cities":
        frame.loc[frame.index[rng.integers(len(frame))], "city"] = "atlantis"
    elif name == "mixed_object_type":  # one state of a track takes another valid type
        rows = np.flatnonzero(tracks == pick(rng, [track, focal]))
        current = frame["object_type"].iloc[rows[-1]]
        frame.loc[frame.index[rows[-1]], "object_type"] = "bus" if current != "bus" else "vehicle"
    elif name == "repeated_index":  # written with its index: av2 reads the scenario fields at label 0
        frame.index = np.arange(len(frame)) // 2
    elif name == "missing_focal":
        frame = frame[tracks != focal]
    elif name == "drop_column":
        frame = frame.drop(columns=[pick(rng, ["track_id", "object_type", "timestep", "position_x", "heading"])])
    return frame


def _av2_map_mutation(name: str, archive: dict, rng: np.random.Generator) -> dict:
    lanes = archive["lane_segments"]
    lane = lanes[pick(rng, sorted(lanes))] if lanes else None
    if name == "no_lanes":
        archive["lane_segments"] = {}
    elif name == "no_map":
        archive["lane_segments"], archive["drivable_areas"], archive["pedestrian_crossings"] = {}, {}, {}
    elif name == "no_drivable_area":
        archive["drivable_areas"] = {}
    elif name == "one_point_lane" and lane is not None:
        for key in ("centerline", "left_lane_boundary", "right_lane_boundary"):
            lane[key] = lane[key][:1]
    elif name == "nan_lane" and lane is not None:
        lane[pick(rng, ["centerline", "left_lane_boundary", "right_lane_boundary"])][0]["x"] = bad_number(rng)
    elif name == "nan_drivable_area" and archive["drivable_areas"]:
        area = archive["drivable_areas"][pick(rng, sorted(archive["drivable_areas"]))]
        area["area_boundary"][0]["y"] = bad_number(rng)
    elif name == "lane_missing_key" and lane is not None:
        del lane[pick(rng, ["centerline", "left_lane_boundary", "successors", "is_intersection"])]
    elif name == "huge_map":
        for segment in lanes.values():
            for key in ("centerline", "left_lane_boundary", "right_lane_boundary"):
                for point in segment[key]:
                    point["x"] += 1e7
    elif name == "dangling_links" and lane is not None:
        lane["successors"] = [123456789]
        lane["left_neighbor_id"] = 987654321
    return archive


# in the order they are applied: the ones that remove tracks or columns come last
AV2_FRAME_MUTATIONS = (
    "nan_state",
    "one_point_track",
    "duplicate_rows",
    "duplicate_timestep",
    "unsorted",
    "unknown_type",
    "huge_coordinates",
    "timestep_out_of_range",
    "wrong_num_timestamps",
    "float_timestep",
    "text_num_timestamps",
    "two_cities",
    "mixed_object_type",
    "repeated_index",
    "missing_focal",
    "drop_column",
)
# in the order they are applied: removing a lane's key comes last
AV2_MAP_MUTATIONS = (
    "no_lanes",
    "no_map",
    "no_drivable_area",
    "one_point_lane",
    "nan_lane",
    "nan_drivable_area",
    "huge_map",
    "dangling_links",
    "lane_missing_key",
)
AV2_BYTE_MUTATIONS = (
    "truncated_parquet",
    "empty_parquet",
    "garbage_parquet",
    "truncated_map",
    "empty_map",
    "missing_map",
)


@pytest.fixture(scope="module")
def av2_source(shared_data: Path) -> tuple[pd.DataFrame, dict, Scene]:
    directory = shared_data / "av2" / "forecasting" / AV2_ID
    frame = pd.read_parquet(directory / f"scenario_{AV2_ID}.parquet")
    archive = json.loads((directory / f"log_map_archive_{AV2_ID}.json").read_text())
    return frame, archive, load_av2_scenario(directory)


def _write_av2(frame: pd.DataFrame, archive: dict, mutations: list[str], seed: int) -> Path:
    rng = np.random.default_rng(seed)
    frame, archive = frame.copy(), json.loads(json.dumps(archive))
    for name in sorted(set(mutations) & set(AV2_FRAME_MUTATIONS), key=AV2_FRAME_MUTATIONS.index):
        frame = _av2_frame_mutation(name, frame, rng)
    for name in sorted(set(mutations) & set(AV2_MAP_MUTATIONS), key=AV2_MAP_MUTATIONS.index):
        archive = _av2_map_mutation(name, archive, rng)
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index="repeated_index" in mutations)
    parquet, map_json = buffer.getvalue(), json.dumps(archive).encode()
    for name in mutations:
        if name == "truncated_parquet":
            parquet = parquet[: int(rng.integers(0, max(len(parquet), 1)))]
        elif name == "empty_parquet":
            parquet = b""
        elif name == "garbage_parquet":
            parquet = rng.bytes(int(rng.integers(1, 4000)))
        elif name == "truncated_map":
            map_json = map_json[: int(rng.integers(0, max(len(map_json), 1)))]
        elif name == "empty_map":
            map_json = b""
    directory = scratch_dir() / AV2_ID  # av2 reads the log id from the map's file name
    directory.mkdir()
    (directory / f"scenario_{AV2_ID}.parquet").write_bytes(parquet)
    if "missing_map" not in mutations:
        (directory / f"log_map_archive_{AV2_ID}.json").write_bytes(map_json)
    return directory


@pytest.mark.parametrize("mutation", AV2_FRAME_MUTATIONS + AV2_MAP_MUTATIONS + AV2_BYTE_MUTATIONS)
@settings(FUZZ, max_examples=3)
@given(seed=st.integers(0, 2**32 - 1))
def test_av2_single_corruption(av2_source, mutation: str, seed: int):
    frame, archive, reference = av2_source
    directory = _write_av2(frame, archive, [mutation], seed)
    check_outcome("av2", lambda: load_av2_scenario(directory), directory, reference, [mutation])


@settings(FUZZ, max_examples=15)
@given(
    mutations=st.lists(
        st.sampled_from(AV2_FRAME_MUTATIONS + AV2_MAP_MUTATIONS + AV2_BYTE_MUTATIONS), min_size=2, max_size=3
    ),
    seed=st.integers(0, 2**32 - 1),
)
def test_av2_combined_corruptions(av2_source, mutations: list[str], seed: int):
    frame, archive, reference = av2_source
    directory = _write_av2(frame, archive, mutations, seed)
    check_outcome("av2", lambda: load_av2_scenario(directory), directory, reference, mutations)


# ---- through load_splits: fail naming the file, or skip and count ----------------------------------
def test_bad_files_fail_naming_the_file_or_are_counted_with_skip_invalid(av1_source, tmp_path: Path):
    frame, _ = av1_source
    root = tmp_path / "av1"
    root.mkdir()
    mutations = ["truncated", "nan_coordinate", "agent_gap_now", "unknown_type", "empty"]
    for index, mutation in enumerate(mutations):
        _write_av1(frame, [mutation], index).replace(root / f"bad_{mutation}.csv")
    for index in range(3):
        _write_av1(frame, [], index).replace(root / f"good_{index}.csv")
    config = {"name": "av1", "root": str(root), "cache_dir": str(tmp_path / "cache"), "num_workers": 0}
    config.update(num_train=8, num_val=2, num_test=0, num_observed=20, num_future=30)

    with pytest.raises(DataError) as failure:
        load_splits(DataConfig(**config), progress=False)
    assert failure.value.path.parent == root and str(failure.value.path) in str(failure.value)

    loaded = load_splits(DataConfig(**config, skip_invalid=True), progress=False)
    assert sum(len(scenes) for scenes in loaded.splits.values()) == 3
    assert len(loaded.skipped) == len(mutations)
    assert sorted(Path(path).name for path, _ in loaded.skipped.skipped) == sorted(f"bad_{m}.csv" for m in mutations)
    assert sum(loaded.skipped.problems.values()) == len(mutations)


# ---- the scene cache: damage is detected, never raised, never half-loaded -------------------------
CACHE_DAMAGE = ("truncate_shard", "flip_shard_byte", "delete_shard", "delete_manifest", "garble_manifest")


def _manifest_garbage(rng: np.random.Generator, manifest: dict) -> bytes:
    choice = int(rng.integers(6))
    if choice == 0:
        return rng.bytes(int(rng.integers(0, 200)))
    if choice == 1:
        return json.dumps(pick(rng, [[], "manifest", 3, None])).encode()
    if choice == 2:  # format_version has a default: without it the manifest is still whole
        del manifest[pick(rng, sorted(set(manifest) - {"format_version"}))]
    elif choice == 3:
        manifest["shards"] = [pick(rng, [1, "x", None, {"name": "train-00000.pkl"}])]
    elif choice == 4:
        manifest["counts"] = {"train": "many"}
    else:
        manifest["shards"][0]["split"] = "elsewhere"
    return json.dumps(manifest).encode()


def _cache_config(cache_dir: Path) -> DataConfig:
    return DataConfig(num_train=4, num_val=2, num_test=2, num_workers=0, cache_dir=str(cache_dir))


@pytest.fixture(scope="module")
def cached_scenes(tmp_path_factory) -> Path:
    """A small synthetic cache, generated once; each example damages a copy of it."""
    return load_splits(_cache_config(tmp_path_factory.mktemp("cache")), progress=False).cache_dir


@settings(FUZZ, max_examples=30)
@given(damage=st.sampled_from(CACHE_DAMAGE), seed=st.integers(0, 2**32 - 1))
def test_damaged_cache_is_rejected_then_rebuilt_identically(cached_scenes: Path, damage: str, seed: int):
    key, rng = cached_scenes.name, np.random.default_rng(seed)
    directory = Path(shutil.copytree(cached_scenes, scratch_dir() / key))
    shard = pick(rng, sorted(directory.glob("*.pkl")))
    manifest = directory / MANIFEST_NAME
    data = shard.read_bytes()
    if damage == "truncate_shard":
        shard.write_bytes(data[: int(rng.integers(0, len(data)))])
    elif damage == "flip_shard_byte":
        position = int(rng.integers(len(data)))
        shard.write_bytes(data[:position] + bytes([data[position] ^ int(rng.integers(1, 256))]) + data[position + 1 :])
    elif damage == "delete_shard":
        shard.unlink()
    elif damage == "delete_manifest":
        manifest.unlink()
    else:
        manifest.write_bytes(_manifest_garbage(rng, json.loads(manifest.read_text())))
    assert read_cache(directory, key) is None
    OUTCOMES[("cache", f"rejected:{damage}")] += 1

    rebuilt = load_splits(_cache_config(directory.parent), progress=False)
    assert rebuilt.cache_dir == directory
    original = read_cache(cached_scenes, key)
    for split, scenes in original.items():
        assert [s.scene_id for s in rebuilt.splits[split]] == [s.scene_id for s in scenes]
        for new, old in zip(rebuilt.splits[split], scenes, strict=True):
            np.testing.assert_array_equal(new.agents.position, old.agents.position)
    assert read_cache(directory, key) is not None


# ---- invalid config: rejected before any work starts ------------------------------------------------
def test_invalid_config_fails_fast_naming_the_key(tmp_path: Path):
    result = subprocess.run(
        train_command(tmp_path, "profile=smoke", "reward.alpha=2"),
        cwd=tmp_path,
        env=train_env(f"sqlite:///{tmp_path / 'mlflow.db'}"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0
    assert "reward.alpha" in result.stderr, result.stderr[-2000:]
    # rejected before any work (timing belongs to benchmarks): only Hydra's run folder, no data, stages or store
    assert {p.name for p in tmp_path.iterdir()} <= {"outputs"}, sorted(p.name for p in tmp_path.iterdir())


# ---- inputs av2's own parser mishandles: each rejection says what is wrong, in words -----------------
@pytest.mark.parametrize(
    ("mutation", "problem", "words"),
    [
        ("repeated_index", "bad_index", "index must be unique"),
        ("float_timestep", "wrong_dtype", "column 'timestep' has dtype float64, expected integer"),
        ("text_num_timestamps", "wrong_dtype", "column 'num_timestamps'"),
        ("two_cities", "inconsistent", "column 'city' holds 2 values"),
        ("mixed_object_type", "inconsistent", "column 'object_type' changes within track"),
        ("unknown_type", "unknown_type", "spaceship"),
        ("timestep_out_of_range", "timestep_out_of_range", "column 'timestep' spans"),
        ("missing_focal", "missing_agent", "focal_track_id"),
        ("drop_column", "missing_column", "are missing"),
    ],
)
def test_av2_table_checks_name_the_problem_before_the_official_parser(av2_source, mutation, problem, words):
    frame, archive, _ = av2_source
    directory = _write_av2(frame, archive, [mutation], seed=3)
    with pytest.raises(DataError) as failure:
        load_av2_scenario(directory)
    assert failure.value.problem == problem, str(failure.value)
    assert words in str(failure.value) and f"scenario_{AV2_ID}.parquet" in str(failure.value)
