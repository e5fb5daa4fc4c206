"""Helpers of `hybrid.stages` that every row's metrics go through."""

from __future__ import annotations

import math

import numpy as np

from hybrid.stages import mode_entropy


def test_mode_entropy_is_log_k_for_uniform_modes_and_zero_for_a_sure_one():
    uniform = np.full((4, 6), 1 / 6, np.float32)
    sure = np.eye(6, dtype=np.float32)[[0, 3]]
    assert math.isclose(mode_entropy(uniform), math.log(6), rel_tol=1e-6)
    assert mode_entropy(sure) < 1e-9
    assert math.isclose(mode_entropy(np.concatenate([uniform[:2], sure])), math.log(6) / 2, rel_tol=1e-6)
