"""Argoverse 1 HD maps: a small map in argoverse-api's format read back, the drivable area against
argoverse-api's own raster lookup, the shared sample with maps (through `load_splits` and the CLI),
and each kind of bad map input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from benchmarks import bench_av1_map
from hybrid.core.validation import ConfigError
from hybrid.data.argoverse1 import load_av1_csv
from hybrid.data.argoverse1_map import HALF_LANE_WIDTH, add_av1_map, city_map_for
from hybrid.data.config import DataConfig
from hybrid.data.errors import DataError
from hybrid.data.geometry import NUM_LANE_POINTS, points_in_drivable_area
from hybrid.data.scene import NO_LANE, TrafficLight, TurnDirection
from hybrid.data.sources import check_source, load_splits
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate
from tests.cli import run_train
from tests.data.av1_maps import MapLane, argoverse_lookup, translation, write_city_map, write_maps_following_tracks

RADIUS = 50.0
STEPS = 50


def _lanes() -> list[MapLane]:
    east = np.stack([np.linspace(100.0, 130.0, 4), np.full(4, 200.0)], axis=1)
    turn = np.array([[130.0, 200.0], [136.0, 201.5], [139.0, 206.0], [140.0, 215.0]])
    west = east[::-1] + np.array([0.0, 3.8])
    return [
        MapLane(10, east, has_traffic_control=True, l_neighbor_id=20, successors=(11,)),
        MapLane(11, turn, "LEFT", is_intersection=True, predecessors=(10,), successors=(31, 99)),
        MapLane(20, west, r_neighbor_id=10),
        MapLane(31, np.array([[600.0, 600.0], [610.0, 600.0]]), predecessors=(11,)),  # in the city, not local
    ]


def _raster(seed: int = 0) -> np.ndarray:
    """Blocks of 4 x 4 pixels drawn at random, and a few lone pixels: both kinds of rectangle."""
    rng = np.random.default_rng(seed)
    raster = np.kron(rng.random((250, 220)) < 0.5, np.ones((4, 4), np.uint8)).astype(np.uint8)
    raster[rng.integers(0, 1000, 300), rng.integers(0, 880, 300)] ^= 1
    return raster


# city → image: u = -y + 1010, v = x - 40, so the 1000 x 880 raster covers x in [40, 1040), y in [130, 1010)
ROTATED = translation(1010.0, -40.0, quarter_turns=1)


def _write_sequence(path: Path, city: str, shift: float = 0.0) -> Path:
    """A sequence whose AGENT drives east along lane 10 at 10 m/s, with a parked AV and one other car."""
    time = np.arange(STEPS) * 0.1
    tracks = {
        "agent": ("AGENT", np.stack([95.0 + 10.0 * time + shift, np.full(STEPS, 200.2)], axis=1)),
        "av": ("AV", np.tile([120.0, 196.0], (STEPS, 1))),
        "other": ("OTHERS", np.stack([128.0 - 8.0 * time, np.full(STEPS, 203.9)], axis=1)),
    }
    rows = [
        (t, track_id, kind, x, y, city)
        for track_id, (kind, xy) in tracks.items()
        for t, (x, y) in zip(1000.0 + time, xy, strict=True)
    ]
    frame = pd.DataFrame(rows, columns=["TIMESTAMP", "TRACK_ID", "OBJECT_TYPE", "X", "Y", "CITY_NAME"])
    frame.to_csv(path, index=False)
    return path


@pytest.fixture
def small_map(tmp_path: Path) -> tuple[Path, Path]:
    """A PIT map in the official format and a sequence on it."""
    maps = tmp_path / "map_files"
    write_city_map(maps, "PIT", _lanes(), _raster(), ROTATED)
    return maps, _write_sequence(tmp_path / "1.csv", "PIT")


def test_small_official_map_reads_back_lanes_links_and_attributes(small_map):
    maps, sequence = small_map
    scene = add_av1_map(load_av1_csv(sequence), maps, RADIUS)
    lanes = scene.lanes
    assert scene.has_map and scene.metadata["lane_ids"] == [10, 11, 20]  # lane 31 lies beyond the radius
    assert scene.metadata["lane_has_traffic_control"] == [True, False, False]
    assert lanes.centerline.shape == (3, NUM_LANE_POINTS, 2)
    np.testing.assert_allclose(lanes.centerline[0, [0, -1]], [[100.0, 200.0], [130.0, 200.0]])
    np.testing.assert_allclose(lanes.centerline[1, [0, -1]], [[130.0, 200.0], [140.0, 215.0]])
    # boundaries at half the lane width, the left one on the left of the direction of travel (north for lane 10)
    np.testing.assert_allclose(lanes.left_boundary[0, :, 1], 200.0 + HALF_LANE_WIDTH, atol=1e-5)
    np.testing.assert_allclose(lanes.right_boundary[0, :, 1], 200.0 - HALF_LANE_WIDTH, atol=1e-5)
    np.testing.assert_allclose(lanes.left_boundary[2, :, 1], 203.8 - HALF_LANE_WIDTH, atol=1e-5)  # lane 20 runs west
    np.testing.assert_array_equal(lanes.turn_direction, [TurnDirection.STRAIGHT, TurnDirection.LEFT, 0])
    np.testing.assert_array_equal(lanes.is_intersection, [False, True, False])
    assert (lanes.traffic_light == TrafficLight.NONE).all() and lanes.traffic_light.shape == (3, STEPS)
    # links to lane 31 (outside the radius) and 99 (not in the map) are dropped
    np.testing.assert_array_equal(lanes.successors[:, 0], [1, NO_LANE, NO_LANE])
    np.testing.assert_array_equal(lanes.predecessors[:, 0], [NO_LANE, 0, NO_LANE])
    np.testing.assert_array_equal(lanes.left_neighbor, [2, NO_LANE, NO_LANE])
    np.testing.assert_array_equal(lanes.right_neighbor, [NO_LANE, NO_LANE, 0])
    assert scene.metadata["map_files"][0].endswith("pruned_argoverse_PIT_10314_vector_map.xml")


@pytest.mark.parametrize("transform", [ROTATED, translation(-40.0, -130.0)], ids=["rotated", "translated"])
def test_drivable_area_holds_exactly_what_argoverse_api_calls_drivable(tmp_path: Path, transform: np.ndarray):
    raster = _raster(seed=1) if transform is ROTATED else _raster(seed=1).T.copy()
    maps = tmp_path / "map_files"
    write_city_map(maps, "PIT", _lanes(), raster, transform)
    scene = add_av1_map(load_av1_csv(_write_sequence(tmp_path / "1.csv", "PIT")), maps, RADIUS)
    positions = scene.agents.position[scene.agents.valid]
    low, high = positions.min(axis=0) - RADIUS + 1.0, positions.max(axis=0) + RADIUS - 1.0
    points = np.random.default_rng(2).uniform(low, high, (20000, 2))
    expected = argoverse_lookup(points, raster, transform)
    assert 0.3 < expected.mean() < 0.7
    np.testing.assert_array_equal(points_in_drivable_area(points, scene.drivable_area), expected)
    assert len(scene.drivable_area) < expected.size / 10  # runs of pixels merged, not one polygon per pixel


def test_a_city_map_is_parsed_once_per_process_and_again_when_its_file_changes(small_map):
    maps, _ = small_map
    first = city_map_for(maps, "PIT")
    assert city_map_for(maps, "PIT") is first
    write_city_map(maps, "PIT", _lanes()[:2], _raster(), ROTATED)
    assert city_map_for(maps, "PIT").lane_ids.tolist() == [10, 11]


def _break_xml(text: str) -> str:
    return text[: len(text) // 2]


XML = "pruned_argoverse_PIT_10314_vector_map.xml"
RASTER = "PIT_10314_driveable_area_mat_2019_05_28.npy"
TRANSFORM = "PIT_10314_npyimage_to_city_se2_2019_05_28.npy"


@pytest.mark.parametrize(
    ("edit", "named", "problem", "detail"),
    [
        ("missing_city", "pruned_argoverse_PIT_*_vector_map.xml", "missing_file", "found none"),
        ("missing_raster", "PIT_10314_driveable_area_mat_*.npy", "missing_file", "found none"),
        ("malformed_xml", XML, "unreadable", "malformed XML"),
        ("bad_boolean", XML, "bad_field", "tag 'is_intersection' = 'Maybe'"),
        ("unknown_node", XML, "bad_field", "<nd ref=12345> names no <node>"),
        ("missing_tag", XML, "missing_column", "lacks tag(s) ['r_neighbor_id']"),
        ("nan_node", XML, "nan_coordinates", "attribute 'x' = 'nan'"),
        ("not_covering", RASTER, "map_not_covering", "does not cover sequence"),
        ("raster_3d", RASTER, "bad_field", "expected [H, W]"),
        ("truncated_raster", RASTER, "unreadable", "cannot read the .npy array"),
        ("scaled_transform", TRANSFORM, "bad_field", "rigid motion"),
    ],
)
def test_bad_map_input_raises_a_data_error_naming_the_file(tmp_path: Path, edit, named, problem, detail):
    maps = tmp_path / "map_files"
    xml_path, raster_path, transform_path = write_city_map(maps, "PIT", _lanes(), _raster(), ROTATED)
    sequence = _write_sequence(tmp_path / "1.csv", "PIT", shift=1000.0 if edit == "not_covering" else 0.0)
    text = xml_path.read_text()
    if edit == "missing_city":
        for path in (xml_path, raster_path, transform_path):
            path.rename(path.with_name(path.name.replace("PIT", "MIA").replace("10314", "10316")))
    elif edit == "missing_raster":
        raster_path.unlink()
    elif edit == "malformed_xml":
        xml_path.write_text(_break_xml(text))
    elif edit == "bad_boolean":
        xml_path.write_text(text.replace('k="is_intersection" v="True"', 'k="is_intersection" v="Maybe"', 1))
    elif edit == "unknown_node":
        xml_path.write_text(text.replace('<nd ref="0" />', '<nd ref="12345" />', 1))
    elif edit == "missing_tag":
        xml_path.write_text(text.replace('<tag k="r_neighbor_id" v="None" />', "", 1))
    elif edit == "nan_node":
        xml_path.write_text(text.replace('x="100.0"', 'x="nan"', 1))
    elif edit == "raster_3d":
        np.save(raster_path, _raster()[..., None])
    elif edit == "truncated_raster":
        raster_path.write_bytes(raster_path.read_bytes()[:100])
    elif edit == "scaled_transform":
        np.save(transform_path, ROTATED * [[2.0], [2.0], [1.0]])
    with pytest.raises(DataError) as caught:
        add_av1_map(load_av1_csv(sequence), maps, RADIUS)
    assert caught.value.path == maps / named and caught.value.problem == problem
    assert str(maps / named) in str(caught.value) and detail in str(caught.value)


def _sample_config(shared_data: Path, tmp_path: Path, maps: Path | None, **overrides) -> DataConfig:
    root = shared_data / "av1" / "forecasting_sample"
    counts = {"num_train": 0, "num_val": 5, "num_test": 0, "num_workers": 0}
    return DataConfig(
        name="av1",
        root=str(root),
        map_root=str(maps) if maps else None,
        cache_dir=str(tmp_path / "cache"),
        **{**counts, **overrides},
    )


@pytest.fixture
def sample_maps(shared_data: Path, tmp_path: Path) -> Path:
    """Maps in the official format whose lanes follow the AGENTs of the shared AV1 sample."""
    maps = tmp_path / "map_files"
    write_maps_following_tracks(sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv")), maps)
    return maps


def test_shared_sample_with_maps_loads_cached_and_keyed_on_the_map(shared_data: Path, tmp_path: Path, sample_maps):
    config = _sample_config(shared_data, tmp_path, sample_maps)
    data = load_splits(config, progress=False)
    scenes = data.splits["val"]
    assert len(scenes) == 5 and all(scene.has_map and len(scene.drivable_area) > 0 for scene in scenes)
    assert load_splits(config, progress=False).manifest_hash == data.manifest_hash
    parallel = load_splits(dataclasses.replace(config, num_workers=2, cache_dir=str(tmp_path / "p")), progress=False)
    for a, b in zip(parallel.splits["val"], scenes, strict=True):
        np.testing.assert_array_equal(a.lanes.centerline, b.lanes.centerline)
        np.testing.assert_array_equal(a.drivable_area.vertices, b.drivable_area.vertices)

    xml = next(sample_maps.glob("pruned_argoverse_MIA_*.xml"))
    text = xml.read_text()
    digit = text.index('x="') + 3
    xml.write_text(text[:digit] + ("2" if text[digit] == "1" else "1") + text[digit + 1 :])  # same size, moved node
    assert load_splits(config, progress=False).manifest_hash != data.manifest_hash

    map_free = load_splits(_sample_config(shared_data, tmp_path, None), progress=False)
    assert not any(scene.has_map for scene in map_free.splits["val"])
    other_radius = _sample_config(shared_data, tmp_path, None, map_radius=10.0)
    assert load_splits(other_radius, progress=False).manifest_hash == map_free.manifest_hash  # map keys unhashed


def test_lane_following_beats_constant_velocity_with_the_sample_maps(shared_data: Path, tmp_path: Path, sample_maps):
    scenes = load_splits(_sample_config(shared_data, tmp_path, sample_maps), progress=False).splits["val"]
    turning = [scene for scene in scenes if scene.scene_id == "2645"]  # the AGENT turns right onto its lane
    for subset in (turning, scenes):
        cv = evaluate(ConstantVelocityPredictor().predict(subset), subset, EvalConfig())
        lane = evaluate(LaneFollowingPredictor().predict(subset), subset, EvalConfig())
        assert lane["minFDE"] < cv["minFDE"] and lane["minADE"] < cv["minADE"]
        assert 0.0 < cv["DAC"] < 1.0 and 0.0 < lane["DAC"] <= 1.0


def test_map_config_errors_name_the_key(shared_data: Path, tmp_path: Path):
    with pytest.raises(ConfigError, match=r"data\.map_root"):
        check_source(DataConfig(name="av2", root=str(tmp_path), map_root=str(tmp_path)))
    with pytest.raises(ConfigError, match=r"data\.map_radius"):
        DataConfig(name="av1", root=str(tmp_path), map_radius=0.0)
    with pytest.raises(ConfigError, match=r"data\.map_root.*not a directory"):
        load_splits(_sample_config(shared_data, tmp_path, tmp_path / "absent"), progress=False)
    with pytest.raises(ConfigError, match=r"data\.map_root.*no Argoverse 1 map files"):
        load_splits(_sample_config(shared_data, tmp_path, tmp_path), progress=False)


@pytest.mark.slow
def test_baseline_stage_on_the_sample_with_maps_logs_dac_and_lane_following_wins(
    shared_data: Path, tmp_path: Path, sample_maps
):
    root = shared_data / "av1" / "forecasting_sample"
    tracking_uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    overrides = ["stage=baseline", "profile=smoke", "data=av1", f"data.root={root}", f"data.map_root={sample_maps}"]
    counts = ["data.num_train=0", "data.num_val=5", "data.num_test=0", "tracking.experiment=av1_maps"]
    result = run_train(tmp_path, tracking_uri, *overrides, *counts, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-6000:]
    client = MlflowClient(tracking_uri)
    experiment = client.get_experiment_by_name("av1_maps")
    found = [r for r in client.search_runs([experiment.experiment_id]) if "row" in r.data.tags]
    metrics = {run.data.tags["row"]: run.data.metrics for run in found}
    assert set(metrics) == {"cv", "lane_follow"}
    assert all(0.0 < row["val_DAC"] <= 1.0 for row in metrics.values())
    assert metrics["lane_follow"]["val_minFDE"] < metrics["cv"]["val_minFDE"]
    assert metrics["lane_follow"]["val_minADE"] < metrics["cv"]["val_minADE"]


def test_map_benchmark_quick_mode_reports_every_figure():
    results = bench_av1_map.run(quick=True)
    assert results["rectangles_per_sequence"] > 0 and results["lanes_per_sequence"] > 0
    for figures in results["drivable_area_test"].values():
        assert figures["identical"] and figures["banded_ms_per_1000_points"] > 0 and figures["edges_per_scene"] > 0
