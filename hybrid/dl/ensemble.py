"""`DLEnsemble`: the K modes of several independently trained DL stages, pooled and fused back into K.

A deep ensemble (Lakshminarayanan et al., 2017) in the form motion-forecasting entries use it: every member's
modes enter one pool, weighted by the member's mode probability over the number of members, and a weighted
k-means on the endpoints groups the pool into K modes. Not the paper's method (README "Deviations"): it is the
`dl_ensemble` row's predictor (hybrid/ensemble_rows.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hybrid.core.prediction import Prediction
from hybrid.data.scene import Scene
from hybrid.dl.predictor import DLPredictor

FUSION_RADIUS = 2.0  # m: seeds closer than this at the endpoint merge (AV1's miss threshold; 1 and 3 m measured)
KMEANS_ITERATIONS = 10  # real_dev's fused modes stop changing within 10 (split 1, two members)


def fuse_modes(
    trajectories: np.ndarray, probabilities: np.ndarray, num_modes: int, radius: float = FUSION_RADIUS
) -> tuple[np.ndarray, np.ndarray]:
    """Fuse `P` pooled modes `[N, P, F, 2]` with weights `[N, P]` into `num_modes`: `[N, K, F, 2]`, `[N, K]`.

    Seeds by greedy non-maximum suppression on the endpoints: the most probable mode first, then the most
    probable one whose endpoint lies farther than `radius` from every seed so far (where none does, the most
    probable of the rest). Then weighted k-means on the endpoints: each pooled mode joins its nearest centre,
    a centre becomes its members' probability-weighted mean trajectory and takes their summed probability; a
    centre that no mode joins keeps its trajectory at probability 0, so the probabilities keep their sum.
    """
    n, pool = probabilities.shape
    if pool < num_modes:
        raise ValueError(f"{pool} pooled modes cannot give {num_modes}")
    endpoints = trajectories[:, :, -1]  # [N, P, 2]
    rows = np.arange(n)
    picked = np.zeros((n, pool), bool)
    covered = np.zeros((n, pool), bool)  # within `radius` of a seed
    seeds = np.empty((n, num_modes), np.int64)
    for k in range(num_modes):
        open_modes = ~picked & ~covered
        candidates = np.where(open_modes.any(axis=1, keepdims=True), open_modes, ~picked)
        seeds[:, k] = np.where(candidates, probabilities, -np.inf).argmax(axis=1)
        picked[rows, seeds[:, k]] = True
        covered |= np.linalg.norm(endpoints - endpoints[rows, seeds[:, k]][:, None], axis=-1) <= radius
    centres = trajectories[rows[:, None], seeds]  # [N, K, F, 2]
    mass = probabilities[rows[:, None], seeds]
    for _ in range(KMEANS_ITERATIONS):
        distance = np.linalg.norm(endpoints[:, :, None] - centres[:, None, :, -1], axis=-1)  # [N, P, K]
        weights = probabilities[..., None] * (distance.argmin(axis=-1)[..., None] == np.arange(num_modes))
        mass = weights.sum(axis=1)  # [N, K]
        mean = np.einsum("npk,npfd->nkfd", weights, trajectories) / np.maximum(mass, 1e-12)[..., None, None]
        centres = np.where(mass[..., None, None] > 0, mean, centres)
    return centres, mass


class DLEnsemble:
    """Predictor: the members' predictions on the same scenes, fused by `fuse_modes` into K modes.

    :param members: trained DL stages with the same number of modes (e.g. one config, several seeds).
    :param radius: the seeds' suppression radius at the endpoint, in metres.
    """

    name = "dl_ensemble"

    def __init__(self, members: Sequence[DLPredictor], radius: float = FUSION_RADIUS) -> None:
        if len(members) < 2:
            raise ValueError(f"an ensemble needs two members or more, got {len(members)}")
        modes = {member.model_cfg.num_modes for member in members}
        if len(modes) != 1:
            raise ValueError(f"the members predict different numbers of modes: {sorted(modes)}")
        self.members = list(members)
        self.radius = radius

    def predict(self, scenes: list[Scene], member_predictions: Sequence[Prediction] | None = None) -> Prediction:
        """The fused prediction; `member_predictions` (the members' own, on `scenes`) saves predicting twice."""
        predictions = member_predictions or [member.predict(scenes) for member in self.members]
        first = predictions[0]
        for prediction in predictions[1:]:
            same_rows = np.array_equal(prediction.scene_index, first.scene_index) and np.array_equal(
                prediction.agent_index, first.agent_index
            )
            if not same_rows:
                raise ValueError("the members predicted different agents: their configs select other targets")
        pooled = np.concatenate([p.trajectories for p in predictions], axis=1).astype(np.float64)
        weights = np.concatenate([p.probabilities for p in predictions], axis=1).astype(np.float64) / len(predictions)
        trajectories, probabilities = fuse_modes(pooled, weights, first.num_modes, self.radius)
        return Prediction(
            trajectories=trajectories.astype(np.float32),
            probabilities=probabilities.astype(np.float32),
            scene_index=first.scene_index,
            agent_index=first.agent_index,
        )
