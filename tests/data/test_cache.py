"""Sharded scene cache: round trip, invalidation by hash, damage detection, atomic writes, streaming both ways."""

from __future__ import annotations

import dataclasses
import json
import logging
import pickle
from pathlib import Path

import numpy as np
import pytest

from hybrid.data.cache import (
    MANIFEST_NAME,
    CacheError,
    CacheWriter,
    read_cache,
    read_manifest,
    write_cache,
)
from hybrid.data.scene import Agents, Lanes, Scene


def _scene(index: int, num_agents: int = 3, num_steps: int = 8) -> Scene:
    rng = np.random.default_rng(index)
    agents = Agents(
        id=np.array([f"{index}-{a}" for a in range(num_agents)]),
        type=np.zeros(num_agents, np.int8),
        position=rng.normal(size=(num_agents, num_steps, 2)).astype(np.float32),
        heading=rng.normal(size=(num_agents, num_steps)).astype(np.float32),
        velocity=rng.normal(size=(num_agents, num_steps, 2)).astype(np.float32),
        valid=rng.random((num_agents, num_steps)) > 0.2,
        focal=np.arange(num_agents) == 0,
        scored=np.arange(num_agents) < 2,
    )
    return Scene(f"scene-{index}", "synthetic", "straight", 4, 0.1, agents, Lanes.empty(num_steps), None, {"i": index})


def _splits() -> dict[str, list[Scene]]:
    return {"train": [_scene(i) for i in range(5)], "val": [_scene(10)], "test": []}


def _assert_same(a: list[Scene], b: list[Scene]) -> None:
    assert [s.scene_id for s in a] == [s.scene_id for s in b]
    for x, y in zip(a, b, strict=True):
        for name in ("position", "heading", "velocity", "valid", "id", "focal", "scored"):
            np.testing.assert_array_equal(getattr(x.agents, name), getattr(y.agents, name))
        assert x.metadata == y.metadata and x.num_observed == y.num_observed


def _leftover_temp_files(directory: Path) -> list[Path]:
    return [path for path in directory.iterdir() if path.name.endswith(".tmp")]


def test_round_trip_in_shards(tmp_path: Path):
    manifest = write_cache(tmp_path, _splits(), "abc", extra={"note": 1}, shard_size=2)
    assert [shard.name for shard in manifest.shards] == [
        "train-00000.pkl",
        "train-00001.pkl",
        "train-00002.pkl",
        "val-00000.pkl",
    ]
    assert manifest.counts == {"train": 5, "val": 1, "test": 0}
    on_disk = json.loads((tmp_path / MANIFEST_NAME).read_text())
    assert on_disk["config_hash"] == "abc" and on_disk["extra"] == {"note": 1} and on_disk["code_version"]
    loaded = read_cache(tmp_path, "abc")
    for split, scenes in _splits().items():
        _assert_same(loaded[split], scenes)
    assert read_manifest(tmp_path) == manifest
    assert not _leftover_temp_files(tmp_path)


def test_missing_cache_and_other_hash_are_rebuilt(tmp_path: Path, caplog: pytest.LogCaptureFixture):
    assert read_cache(tmp_path / "absent", "abc") is None
    write_cache(tmp_path, _splits(), "abc")
    with caplog.at_level(logging.WARNING):
        assert read_cache(tmp_path, "def") is None
    assert "built for config abc" in caplog.text


@pytest.mark.parametrize("damage", ["truncated", "missing", "flipped", "no_manifest"])
def test_damaged_cache_is_detected_and_rebuilt(tmp_path: Path, caplog: pytest.LogCaptureFixture, damage: str):
    write_cache(tmp_path, _splits(), "abc", shard_size=2)
    shard = tmp_path / "train-00001.pkl"
    data = shard.read_bytes()
    if damage == "truncated":
        shard.write_bytes(data[: len(data) // 2])
    elif damage == "missing":
        shard.unlink()
    elif damage == "flipped":  # same size, other content
        shard.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    else:
        (tmp_path / MANIFEST_NAME).unlink()
    with caplog.at_level(logging.WARNING):
        assert read_cache(tmp_path, "abc") is None
    assert "rebuilding" in caplog.text
    write_cache(tmp_path, _splits(), "abc", shard_size=2)
    _assert_same(read_cache(tmp_path, "abc")["train"], _splits()["train"])


def test_rewrite_removes_stale_shards(tmp_path: Path):
    write_cache(tmp_path, _splits(), "abc", shard_size=2)
    write_cache(tmp_path, {"train": [_scene(0)]}, "def", shard_size=2)
    assert sorted(path.name for path in tmp_path.iterdir()) == [MANIFEST_NAME, "train-00000.pkl"]


def test_failed_write_leaves_no_temp_files_and_no_manifest(tmp_path: Path):
    write_cache(tmp_path, _splits(), "abc")
    unpicklable = dataclasses.replace(_scene(0), metadata={"callback": lambda: None})
    with pytest.raises(Exception, match="pickle"):
        write_cache(tmp_path, {"train": [unpicklable]}, "def")
    assert not _leftover_temp_files(tmp_path)
    assert read_cache(tmp_path, "abc") is None and read_cache(tmp_path, "def") is None


def test_writer_writes_each_shard_once_full_and_the_manifest_last(tmp_path: Path):
    writer = CacheWriter(tmp_path, "abc", ["train", "val"], shard_size=2)
    for index in range(3):
        writer.add("train", _scene(index))
    assert sorted(path.name for path in tmp_path.iterdir()) == ["train-00000.pkl"]  # half-written: no manifest
    assert read_cache(tmp_path, "abc") is None
    manifest = writer.finish()
    assert [shard.count for shard in manifest.shards] == [2, 1] and manifest.counts == {"train": 3, "val": 0}
    _assert_same(read_cache(tmp_path, "abc")["train"], [_scene(i) for i in range(3)])


def test_writer_starts_a_new_shard_at_the_byte_limit(tmp_path: Path):
    one_scene = len(pickle.dumps(_scene(0), protocol=5))
    writer = CacheWriter(tmp_path, "abc", ["train"], shard_size=1000, shard_bytes=2 * one_scene)
    for index in range(5):
        writer.add("train", _scene(index))
    assert [shard.count for shard in writer.finish().shards] == [2, 2, 1]


def test_split_is_read_lazily_within_its_memory_budget(tmp_path: Path):
    scenes = [_scene(i) for i in range(6)]
    manifest = write_cache(tmp_path, {"train": scenes}, "abc", shard_size=1)
    budget = 2 * max(shard.size for shard in manifest.shards)
    train = read_cache(tmp_path, "abc", memory_budget=budget)["train"]
    assert len(train) == 6 and not train._loaded and not train.fits_in_memory
    _assert_same(list(train), scenes)
    assert len(train._loaded) == 2  # the last two shards; the earlier ones were evicted
    for index in (4, 0, -1, 2):
        _assert_same([train[index]], [scenes[index]])
        assert len(train._loaded) <= 2
    _assert_same(train[1:4], scenes[1:4])
    with pytest.raises(IndexError):
        train[6]
    copy = pickle.loads(pickle.dumps(train))  # e.g. into a DataLoader worker: the loaded shards stay behind
    assert not copy._loaded
    _assert_same(list(copy), scenes)
    assert [list(indices) for indices in train.shard_ranges()] == [[i] for i in range(6)]
    _assert_same(list(train.leading_within_budget()), scenes[:2])
    whole = read_cache(tmp_path, "abc")["train"]
    assert whole.fits_in_memory and len(whole.leading_within_budget()) == 6


def test_shard_changed_after_opening_fails_naming_the_file(tmp_path: Path):
    write_cache(tmp_path, _splits(), "abc", shard_size=2)
    train = read_cache(tmp_path, "abc")["train"]
    shard = tmp_path / "train-00001.pkl"
    shard.write_bytes(shard.read_bytes()[:-1])
    assert train[0].scene_id == "scene-0"
    with pytest.raises(CacheError, match=r"train-00001\.pkl"):
        train[2]
