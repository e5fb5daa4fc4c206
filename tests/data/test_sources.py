"""`load_splits`: split assignment, per-split seeds, caching, skip_invalid, worker processes."""

from __future__ import annotations

import logging
import sys
import types
from concurrent.futures import Future
from pathlib import Path

import numpy as np
import pytest

from hybrid.core.validation import ConfigError
from hybrid.data import sources
from hybrid.data.config import DataConfig
from hybrid.data.errors import DataError
from hybrid.data.geometry import NUM_LANE_POINTS
from hybrid.data.scene import Agents, Lanes, Scene
from hybrid.data.sources import (
    CHUNK_SIZE,
    CHUNKS_IN_FLIGHT,
    assign_splits,
    load_prediction_scenes,
    load_splits,
    ordered_map,
)
from tests.av1_files import write_test_obs


@pytest.fixture
def fake_generator(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """Stand in for the synthetic generator; records the (seed, count) of every call."""
    calls: list[tuple[int, int]] = []

    def generate_scenes(synthetic, num_observed, num_future, dt, seed, count, progress):
        calls.append((seed, count))
        steps = num_observed + num_future
        agents = Agents(
            id=np.array(["a"]),
            type=np.zeros(1, np.int8),
            position=np.full((1, steps, 2), seed % 1000, np.float32),
            heading=np.zeros((1, steps), np.float32),
            velocity=np.zeros((1, steps, 2), np.float32),
            valid=np.ones((1, steps), bool),
            focal=np.ones(1, bool),
            scored=np.ones(1, bool),
        )
        return [
            Scene(f"{seed}-{i}", "synthetic", "straight", num_observed, dt, agents, Lanes.empty(steps), None)
            for i in range(count)
        ]

    module = types.ModuleType("hybrid.data.synthetic.generate")
    module.generate_scenes = generate_scenes
    monkeypatch.setitem(sys.modules, "hybrid.data.synthetic.generate", module)
    return calls


def _ids(scenes: list[Scene]) -> list[str]:
    return [scene.scene_id for scene in scenes]


def test_synthetic_splits_have_fixed_seeds_and_are_cached(tmp_path: Path, fake_generator):
    config = DataConfig(cache_dir=str(tmp_path), num_train=4, num_val=2, num_test=3, seed=7)
    data = load_splits(config, progress=False)
    assert {split: len(scenes) for split, scenes in data.splits.items()} == {"train": 4, "val": 2, "test": 3}
    seeds = [seed for seed, _ in fake_generator]
    assert len(set(seeds)) == 3 and data.cache_dir == tmp_path / data.manifest_hash and not data.skipped

    again = load_splits(config, progress=False)
    assert len(fake_generator) == 3  # read from the cache, not generated again
    assert {s: _ids(v) for s, v in again.splits.items()} == {s: _ids(v) for s, v in data.splits.items()}

    bigger = load_splits(DataConfig(cache_dir=str(tmp_path), num_train=5, num_val=2, num_test=3, seed=7), False)
    assert bigger.manifest_hash != data.manifest_hash
    assert _ids(bigger.splits["val"]) == _ids(data.splits["val"])  # val does not depend on the train size
    other_seed = load_splits(DataConfig(cache_dir=str(tmp_path), num_train=4, num_val=2, num_test=3, seed=8), False)
    assert not set(_ids(other_seed.splits["val"])) & set(_ids(data.splits["val"]))


def test_synthetic_generator_feeds_disjoint_cached_splits(tmp_path: Path):
    config = DataConfig(cache_dir=str(tmp_path), num_train=4, num_val=2, num_test=2)
    data = load_splits(config, progress=False)
    ids = [scene.scene_id for scenes in data.splits.values() for scene in scenes]
    assert [len(data.splits[s]) for s in ("train", "val", "test")] == [4, 2, 2] and len(set(ids)) == 8
    scene = data.splits["val"][0]
    assert scene.has_map and scene.lanes.centerline.shape[1] == NUM_LANE_POINTS  # one lane shape for all sources
    cached = load_splits(config, progress=False)
    assert [s.scene_id for scenes in cached.splits.values() for s in scenes] == ids


def _av1(root: Path, cache: Path, **overrides) -> DataConfig:
    return DataConfig(name="av1", root=str(root), cache_dir=str(cache), num_workers=0, **overrides)


def test_flat_directory_is_split_by_seeded_shuffle(shared_data: Path, tmp_path: Path):
    counts = {"num_train": 20, "num_val": 7, "num_test": 5}
    chosen = assign_splits(_av1(shared_data / "av1", tmp_path, **counts))
    assert [len(chosen[s]) for s in ("train", "val", "test")] == [20, 7, 5]
    assert len(set(chosen["train"]) | set(chosen["val"]) | set(chosen["test"])) == 32
    assert assign_splits(_av1(shared_data / "av1", tmp_path, **counts)) == chosen
    assert assign_splits(_av1(shared_data / "av1", tmp_path, seed=1, **counts))["val"] != chosen["val"]
    # the val and test files come first, whatever the train size
    bigger = assign_splits(_av1(shared_data / "av1", tmp_path, **{**counts, "num_train": 30}))
    assert (bigger["val"], bigger["test"]) == (chosen["val"], chosen["test"])


def test_counts_beyond_the_files_use_what_exists(shared_data: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture):
    with caplog.at_level(logging.INFO):
        data = load_splits(_av1(shared_data / "av1", tmp_path, num_train=1000, num_val=7, num_test=5), progress=False)
    assert "data.num_train = 1000 but" in caplog.text and "using 484" in caplog.text
    assert [len(data.splits[s]) for s in ("train", "val", "test")] == [484, 7, 5]
    assert len({scene.scene_id for scenes in data.splits.values() for scene in scenes}) == 496


def test_a_single_scenario_makes_a_val_split(shared_data: Path, tmp_path: Path):
    config = DataConfig(
        name="av2", root=str(shared_data / "av2"), cache_dir=str(tmp_path), num_observed=50, num_future=60
    )
    data = load_splits(config, progress=False)
    assert [len(data.splits[s]) for s in ("train", "val", "test")] == [0, 1, 0]
    assert data.splits["val"][0].has_map


def _link_csvs(shared_data: Path, directory: Path, count: int) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    links = []
    for source in sorted((shared_data / "av1" / "real_dev").glob("*.csv"))[:count]:
        links.append(directory / source.name)
        links[-1].symlink_to(source)
    return links


def test_dataset_split_folders_are_used(shared_data: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture):
    root = tmp_path / "av1"
    _link_csvs(shared_data, root / "train" / "data", 3)
    val = _link_csvs(shared_data, root / "val" / "data", 2)
    with caplog.at_level(logging.INFO):
        data = load_splits(_av1(root, tmp_path / "cache"), progress=False)
    assert [len(data.splits[s]) for s in ("train", "val", "test")] == [3, 2, 0]
    assert sorted(_ids(data.splits["val"])) == sorted(path.stem for path in val)
    assert "no test folder" in caplog.text


def test_skip_invalid_counts_bad_files_and_remembers_them(shared_data: Path, tmp_path: Path):
    root = tmp_path / "av1"
    good = _link_csvs(shared_data, root, 4)
    (root / "empty.csv").write_text("")
    (root / "no_agent.csv").write_text(good[0].read_text().replace("AGENT", "OTHERS"))
    config = _av1(root, tmp_path / "cache", num_train=10, num_val=0, num_test=0, skip_invalid=True)
    data = load_splits(config, progress=False)
    assert len(data.splits["train"]) == 4 and len(data.skipped) == 2
    assert dict(data.skipped.problems) == {"unreadable": 1, "missing_agent": 1}
    assert "skipped 2 files" in data.skipped.summary()
    cached = load_splits(config, progress=False)
    assert cached.skipped.skipped == data.skipped.skipped

    strict = _av1(root, tmp_path / "cache", num_train=10, num_val=0, num_test=0, skip_invalid=False)
    with pytest.raises(DataError) as caught:
        load_splits(strict, progress=False)
    assert str(caught.value.path) in {str(root / "empty.csv"), str(root / "no_agent.csv")}


def test_worker_processes_give_the_same_scenes(shared_data: Path, tmp_path: Path):
    root = tmp_path / "av1"
    _link_csvs(shared_data, root, 24)
    counts = {"num_train": 16, "num_val": 4, "num_test": 4}
    serial = load_splits(_av1(root, tmp_path / "serial", **counts), progress=False)
    config = DataConfig(name="av1", root=str(root), cache_dir=str(tmp_path / "parallel"), num_workers=2, **counts)
    parallel = load_splits(config, progress=False)
    assert parallel.manifest_hash == serial.manifest_hash
    for split, scenes in serial.splits.items():
        assert _ids(parallel.splits[split]) == _ids(scenes)
        for a, b in zip(parallel.splits[split], scenes, strict=True):
            np.testing.assert_array_equal(a.agents.position, b.agents.position)


class _InlineExecutor:
    """Runs each submitted chunk at once and counts the submissions, to watch what is in flight."""

    submitted = 0

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def submit(self, function, *args) -> Future:
        _InlineExecutor.submitted += 1
        future: Future = Future()
        future.set_result(function(*args))
        return future

    def shutdown(self, wait: bool, cancel_futures: bool) -> None:
        pass


def test_parallel_map_keeps_file_order_with_a_few_chunks_in_flight(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(sources, "ProcessPoolExecutor", _InlineExecutor)
    monkeypatch.setattr(_InlineExecutor, "submitted", 0)
    items = list(range(10 * CHUNK_SIZE + 3))
    results = ordered_map(str, [(item,) for item in items], workers=2)
    for consumed, item in enumerate(items, start=1):
        assert next(results) == str(item)
        # every chunk submitted is one being consumed, one already consumed, or one of the few queued ahead
        assert _InlineExecutor.submitted <= -(-consumed // CHUNK_SIZE) + CHUNKS_IN_FLIGHT * 2
    assert next(results, None) is None and _InlineExecutor.submitted == 11


def test_config_mismatches_fail_naming_the_key(shared_data: Path, tmp_path: Path):
    with pytest.raises(ConfigError, match=r"data\.dt"):
        load_splits(_av1(shared_data / "av1", tmp_path, dt=0.2), progress=False)
    with pytest.raises(ConfigError, match=r"data\.root"):
        load_splits(_av1(tmp_path / "absent", tmp_path), progress=False)


def test_observed_only_files_load_in_the_test_split_and_fail_in_a_scored_one(shared_data: Path, tmp_path: Path):
    root = tmp_path / "av1"
    _link_csvs(shared_data, root / "train", 2)
    _link_csvs(shared_data, root / "val", 1)
    sources = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[:2]
    test_obs = [write_test_obs(source, root / "test_obs" / source.name) for source in sources]
    data = load_splits(_av1(root, tmp_path / "cache"), progress=False)
    assert sorted(_ids(data.splits["test"])) == sorted(path.stem for path in test_obs)
    assert not any(scene.agents.valid[:, 20:].any() for scene in data.splits["test"])
    write_test_obs(sources[0], root / "val" / "observed_only.csv")
    with pytest.raises(DataError, match="only the test split may lack the future") as caught:
        load_splits(_av1(root, tmp_path / "cache"), progress=False)
    assert caught.value.path == root / "val" / "observed_only.csv"


def test_prediction_reads_every_test_file_or_every_file_of_a_flat_root(shared_data: Path, tmp_path: Path):
    root = tmp_path / "av1"
    _link_csvs(shared_data, root / "train", 2)
    test = _link_csvs(shared_data, root / "test", 3)
    scenes, skipped = load_prediction_scenes(_av1(root, tmp_path / "cache", num_test=1), progress=False)
    assert sorted(_ids(scenes)) == sorted(path.stem for path in test) and not skipped  # num_test does not cap it
    flat, _ = load_prediction_scenes(_av1(root / "train", tmp_path / "cache"), progress=False)
    assert len(flat) == 2
    (root / "test").rename(root / "elsewhere")
    with pytest.raises(ConfigError, match="no test folder"):
        load_prediction_scenes(_av1(root, tmp_path / "cache"), progress=False)
