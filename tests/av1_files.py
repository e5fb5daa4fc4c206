"""Argoverse 1 files the tests write: an observed-only copy of a sequence, as the released `test_obs` holds."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hybrid.data.argoverse1 import AV1_NUM_OBSERVED


def write_test_obs(source: Path, target: Path) -> Path:
    """`source` cut to its first 20 timestamps (the observed steps, no future), written to `target`."""
    frame = pd.read_csv(source, dtype=str)
    times = frame.TIMESTAMP.astype(float)
    observed = sorted(times.unique())[:AV1_NUM_OBSERVED]
    target.parent.mkdir(parents=True, exist_ok=True)
    frame[times.isin(observed)].to_csv(target, index=False)
    return target
