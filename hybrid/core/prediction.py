"""The hand-off types: the one output every predictor returns (CV, lane-following, DL, hybrid), and the key
positions the DL stage hands to the RL stage, with the joint-sample order both are read in."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.core.files import atomic_write


@dataclass(frozen=True)
class Prediction:
    """K future trajectories for N agents drawn from a list of scenes, in the world frame.

    Row `n` belongs to agent `agent_index[n]` of scene `scene_index[n]`; the trajectories
    cover the scene's future steps (`num_future`), one point per step.
    """

    trajectories: np.ndarray  # [N, K, F, 2] float32
    probabilities: np.ndarray  # [N, K] float32, sums to 1 over K
    scene_index: np.ndarray  # [N] int64
    agent_index: np.ndarray  # [N] int64

    def __post_init__(self) -> None:
        n, k = self.trajectories.shape[:2]
        if self.probabilities.shape != (n, k):
            raise ValueError(f"probabilities shape {self.probabilities.shape} != {(n, k)}")
        if self.scene_index.shape != (n,) or self.agent_index.shape != (n,):
            raise ValueError("scene_index and agent_index must have one entry per trajectory row")

    @property
    def num_modes(self) -> int:
        return int(self.trajectories.shape[1])


@dataclass(frozen=True)
class KeyPositions:
    """The DL stage's hand-off to the RL stage: K modes of key positions per agent, world frame.

    `steps` are the 1-based future steps the key positions belong to (default 10, 20, 30).
    `calibrated` equals `raw` where calibration changed nothing (or there is no map).
    """

    raw: np.ndarray  # [N, K, n_key, 2] float32
    calibrated: np.ndarray  # [N, K, n_key, 2] float32
    probabilities: np.ndarray  # [N, K] float32
    scene_index: np.ndarray  # [N] int64
    agent_index: np.ndarray  # [N] int64
    steps: np.ndarray  # [n_key] int64

    def save(self, path: str | Path) -> None:
        """Write atomically (`atomic_write`), so no half-written file is ever read."""
        archive = io.BytesIO()
        np.savez(archive, **{name: getattr(self, name) for name in _KEY_POSITION_FIELDS})
        atomic_write(path, archive.getvalue())

    @staticmethod
    def load(path: str) -> KeyPositions:
        with np.load(path) as data:
            return KeyPositions(**{name: data[name] for name in _KEY_POSITION_FIELDS})


_KEY_POSITION_FIELDS = ("raw", "calibrated", "probabilities", "scene_index", "agent_index", "steps")


def joint_mode_order(probabilities: np.ndarray) -> np.ndarray:
    """[N, K] mode of each agent in joint sample r: its rank-r mode by probability.

    Joint sample 1 holds every agent's most likely mode, joint sample 2 every agent's second most likely, and
    so on (ties keep the lower mode index first). The RL rollout simulates joint sample r with every agent
    heading for its rank-r key positions, and `evaluate` scores scene compatibility on the same samples, so a
    predictor's modes are paired across agents the same way everywhere.
    """
    return np.argsort(-np.asarray(probabilities), axis=1, kind="stable")


def joint_samples(trajectories: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
    """Trajectories `[N, K, F, 2]` reordered into joint samples: column r is each agent's rank-r mode."""
    order = joint_mode_order(probabilities)
    return np.take_along_axis(trajectories, order[:, :, None, None], axis=1)


def joint_probabilities(probabilities: np.ndarray, focal: np.ndarray) -> np.ndarray:
    """[K] probability of each joint sample of one scene: the focal agent's probability of its rank-r mode.

    `probabilities` [M, K] of the scene's predicted agents, `focal` [M] bool. The focal agent is the one the
    benchmarks score (AV2's worlds carry its probability); with several focal agents, the first one's; with
    none, the normalised product of every agent's rank-r probabilities.
    """
    ranked = np.take_along_axis(probabilities, joint_mode_order(probabilities), axis=1)
    if focal.any():
        return ranked[int(np.flatnonzero(focal)[0])].astype(np.float64)
    product = np.prod(ranked.astype(np.float64), axis=0)
    return product / max(float(product.sum()), 1e-300)


def rows_by_scene(scene_index: np.ndarray, num_scenes: int) -> list[np.ndarray]:
    """Row indices of each scene, in scene order, so that per-scene work needs no search."""
    if scene_index.size and (scene_index.min() < 0 or scene_index.max() >= num_scenes):
        raise ValueError(f"scene_index must lie in [0, {num_scenes})")
    order = np.argsort(scene_index, kind="stable")
    bounds = np.searchsorted(scene_index[order], np.arange(num_scenes + 1))
    return [order[bounds[s] : bounds[s + 1]] for s in range(num_scenes)]
