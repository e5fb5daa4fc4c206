"""Determinism on CPU: one seed gives bit-identical data and identical val metrics; another seed other data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hybrid.data.config import DataConfig
from hybrid.data.scene import Scene
from hybrid.data.sources import SPLITS, load_splits
from hybrid.stages import Results
from tests.cli import TINY_RL, run_in_process


def scene_arrays(scene: Scene) -> dict[str, np.ndarray]:
    """Every array of a scene, by dotted name."""
    arrays = {}
    for part in ("agents", "lanes", "drivable_area"):
        value = getattr(scene, part)
        if value is not None:
            arrays.update({f"{part}.{f.name}": getattr(value, f.name) for f in dataclasses.fields(value)})
    return arrays


def assert_identical(first: list[Scene], second: list[Scene]) -> None:
    assert [s.scene_id for s in first] == [s.scene_id for s in second]
    for a, b in zip(first, second, strict=True):
        arrays_a, arrays_b = scene_arrays(a), scene_arrays(b)
        assert arrays_a.keys() == arrays_b.keys()
        for name, value in arrays_a.items():
            assert value.dtype == arrays_b[name].dtype and value.tobytes() == arrays_b[name].tobytes(), name


def test_synthetic_data_is_bit_identical_per_seed_and_differs_across_seeds(tmp_path: Path):
    def generate(seed: int, cache: str):
        cfg = DataConfig(num_train=6, num_val=3, num_test=3, seed=seed, num_workers=0, cache_dir=str(tmp_path / cache))
        return load_splits(cfg, progress=False)

    first, again, other = generate(0, "a"), generate(0, "b"), generate(1, "c")
    assert first.manifest_hash == again.manifest_hash
    for split in SPLITS:  # generated twice (two caches), not read back from one
        assert_identical(first.splits[split], again.splits[split])
    positions = [s.agents.position for s in first.splits["train"]]
    other_positions = [s.agents.position for s in other.splits["train"]]
    assert not all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(positions, other_positions, strict=True))


def val_metrics(results: Results) -> dict[str, dict[str, float]]:
    return {row: {k: v for k, v in metrics.items() if k.startswith("val_")} for row, metrics in results.items()}


@pytest.mark.parametrize(
    ("stage", "check_other_seed"),
    [
        # the RL row also runs with another training seed on the same data: the seed must change what it learns
        pytest.param(["stage=rl", "stage.rows=[rl]", "policy=mlp", *TINY_RL], True, id="rl"),
        # the dl row is the DL stage's own metric; the hybrid row depends on the DL and the RL stage
        pytest.param(
            ["stage=hybrid", "stage.rows=[dl,hybrid]", "trainer.max_epochs=1", "policy=mlp", *TINY_RL],
            False,
            id="dl+hybrid",
        ),
    ],
)
def test_same_seed_gives_identical_val_metrics(
    tmp_path: Path, sqlite_uri: str, stage: list[str], check_other_seed: bool
):
    first = run_in_process(tmp_path / "first", sqlite_uri, *stage)  # one store: rows are never skipped here
    second = run_in_process(tmp_path / "second", sqlite_uri, *stage)  # trained again from scratch: nothing is reused
    assert val_metrics(first) == val_metrics(second)
    assert all(np.isfinite(v) for metrics in val_metrics(first).values() for v in metrics.values())
    if check_other_seed:  # data.seed stays 0: only the training seed differs
        other = run_in_process(tmp_path / "other", sqlite_uri, *stage, "seed=1")
        assert val_metrics(other).keys() == val_metrics(first).keys()
        for row, metrics in val_metrics(first).items():
            assert val_metrics(other)[row]["val_minADE"] != metrics["val_minADE"], row
