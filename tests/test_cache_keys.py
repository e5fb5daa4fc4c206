"""Cache keys, fast: a stage output's key and the data cache's key change with what builds them, and only then.

The end-to-end retraining check is tests/core/test_hashing.py (slow); here the keys themselves are compared, with the
code read from a copy of the package so that a module can be edited without touching the checkout.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from hybrid.config import Config
from hybrid.core import hashing
from hybrid.data.config import DataConfig
from hybrid.data.sources import load_splits
from hybrid.stages import ROW_MODULES, dl_output_dir, rl_output_dir, row_code_hash

AV1_FILES = ("2645.csv", "3700.csv", "3828.csv")


@pytest.fixture
def package_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the package whose source the code hasher reads instead of the checkout's."""
    copy = tmp_path / "package" / "hybrid"
    shutil.copytree(hashing.PACKAGE_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(hashing, "PACKAGE_ROOT", copy)
    return copy


def edit(path: Path) -> None:
    path.write_text(path.read_text() + "\n# an edit\n")


def replace(config: Config, section: str, **changes: object) -> Config:
    return dataclasses.replace(config, **{section: dataclasses.replace(getattr(config, section), **changes)})


def keys(config: Config) -> tuple[Path, Path]:
    return dl_output_dir(config), rl_output_dir(config)


def test_stage_output_keys_follow_their_config_and_match_otherwise(package_copy: Path):
    base = Config()
    dl, rl = keys(base)
    assert keys(Config()) == (dl, rl)  # an equal config: the same outputs
    assert dl.parent.name == "dl" and rl.parent.name == "rl" and dl.name != rl.name
    assert keys(replace(base, "model", dim=32)) == (keys(replace(base, "model", dim=32))[0], rl)
    assert keys(replace(base, "model", dim=32))[0] != dl  # a DL setting: only the DL output moves
    assert keys(replace(base, "reward", alpha=0.8))[0] == dl and keys(replace(base, "reward", alpha=0.8))[1] != rl
    assert keys(replace(base, "data", num_train=7))[0] != dl and keys(replace(base, "data", num_train=7))[1] != rl
    assert all(a != b for a, b in zip(keys(dataclasses.replace(base, seed=1)), (dl, rl), strict=True))
    assert keys(replace(base, "tracking", experiment="elsewhere")) == (dl, rl)  # where runs are logged: no retrain


def test_stage_output_keys_follow_the_code_each_stage_imports(package_copy: Path):
    base = Config()
    dl, rl = keys(base)
    edit(package_copy / "rl" / "env.py")  # imported by the RL stage only
    assert keys(base)[0] == dl and keys(base)[1] != rl
    dl_now, rl_now = keys(base)
    edit(package_copy / "dl" / "losses.py")  # imported by the DL stage only
    assert keys(base)[0] != dl_now and keys(base)[1] == rl_now
    dl_now, rl_now = keys(base)
    edit(package_copy / "data" / "scene.py")  # imported by both
    assert all(a != b for a, b in zip(keys(base), (dl_now, rl_now), strict=True))
    dl_now, rl_now = keys(base)
    edit(package_copy / "report.py")  # imported by neither
    assert keys(base) == (dl_now, rl_now)


@pytest.fixture
def av1_root(shared_data: Path, tmp_path: Path) -> Path:
    root = tmp_path / "av1"
    root.mkdir()
    for name in AV1_FILES:
        shutil.copy(shared_data / "av1" / "forecasting_sample" / name, root / name)
    return root


def av1_config(root: Path, cache: Path) -> DataConfig:
    return DataConfig(
        name="av1", root=str(root), cache_dir=str(cache), num_workers=0, num_train=1, num_val=1, num_test=1
    )


def val_positions(data) -> np.ndarray:
    return data.splits["val"][0].agents.position


def test_data_cache_is_rebuilt_after_a_same_size_edit_of_an_input_file(av1_root: Path, tmp_path: Path):
    config = av1_config(av1_root, tmp_path / "cache")
    first = load_splits(config, progress=False)
    assert load_splits(config, progress=False).manifest_hash == first.manifest_hash  # unchanged: reused
    val_file = av1_root / first.splits["val"][0].scene_id
    val_file = val_file if val_file.is_file() else next(p for p in av1_root.iterdir() if p.stem in val_file.name)
    text = val_file.read_text()
    line_start = text.index("\n") + 1  # the first data row: TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME
    fields = text[line_start : text.index("\n", line_start)].split(",")
    x_at = line_start + len(",".join(fields[:3])) + 1
    digit = text[x_at]
    assert digit.isdigit()
    edited = text[:x_at] + str((int(digit) + 1) % 10) + text[x_at + 1 :]  # the same size, another X
    stat = val_file.stat()
    val_file.write_text(edited)
    os.utime(val_file, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert val_file.stat().st_size == stat.st_size
    second = load_splits(config, progress=False)
    assert second.manifest_hash != first.manifest_hash
    assert not np.array_equal(val_positions(second), val_positions(first))  # parsed again, not read back


def test_data_cache_key_follows_the_loader_code(av1_root: Path, tmp_path: Path, package_copy: Path):
    config = av1_config(av1_root, tmp_path / "cache")
    first = load_splits(config, progress=False).manifest_hash
    edit(package_copy / "rl" / "env.py")  # not part of loading
    assert load_splits(config, progress=False).manifest_hash == first
    edit(package_copy / "data" / "argoverse1.py")  # the AV1 parser
    assert load_splits(config, progress=False).manifest_hash != first


def test_data_cache_key_follows_the_generator_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    calls = []
    from hybrid.data import sources

    def generate(self, cfg, seed, count, progress):  # the synthetic generator, stood in for: when it runs matters
        calls.append(cfg.synthetic.max_agents)
        return []

    once = len(sources.SPLITS)  # one call per split builds the cache once

    monkeypatch.setattr(sources.SyntheticSource, "generate", generate)
    config = DataConfig(cache_dir=str(tmp_path), num_train=2, num_val=1, num_test=1)
    first = load_splits(config, progress=False)
    assert load_splits(config, progress=False).manifest_hash == first.manifest_hash and calls == [40] * once
    fewer = dataclasses.replace(config, synthetic=dataclasses.replace(config.synthetic, max_agents=12))
    assert load_splits(fewer, progress=False).manifest_hash != first.manifest_hash
    assert calls == [40] * once + [12] * once
    # where the cache lives and how many workers build it are not part of the key
    moved = dataclasses.replace(config, num_workers=3)
    assert load_splits(moved, progress=False).manifest_hash == first.manifest_hash
    assert calls == [40] * once + [12] * once


def test_a_row_key_follows_the_code_that_row_runs_not_the_commit(package_copy: Path):
    def row_keys() -> dict[str, str]:
        return {kind: row_code_hash(kind) for kind in ROW_MODULES}

    first = row_keys()
    edit(package_copy / "report.py")  # builds tables from finished runs
    edit(package_copy / "predict.py")  # writes leaderboard files
    before = row_keys()
    assert before == first  # a finished row stays reusable
    dl_rows = {"dl", "dl_spline", "dl_nocalib_spline", "dl_tracker", "hybrid"}
    for path, rows in [
        ("dl/train.py", dl_rows),  # the DL stage: the rows that read it and no other
        ("rl/ppo.py", {"rl", "hybrid"}),  # PPO: the rows that train a policy
        ("rl/vehicle.py", {"rl", "hybrid", "tracker", "dl_tracker"}),  # the bicycle model: every rollout
        ("eval/figures.py", {"hybrid"}),  # Figure 4's panel
        ("eval/metrics.py", set(first)),  # scores every row
        ("tracking/runs.py", set(first)),  # logs every row
        ("stages.py", set(first)),  # runs every row
    ]:
        edit(package_copy / path)
        after = row_keys()
        assert {kind for kind, key in after.items() if key != before[kind]} == rows, path
        before = after
