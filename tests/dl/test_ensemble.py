import numpy as np
import pytest

from hybrid.core.prediction import Prediction
from hybrid.dl.ensemble import DLEnsemble, fuse_modes


def straight_modes(endpoints: list[tuple[float, float]], steps: int = 5) -> np.ndarray:
    """One agent's modes `[1, K, F, 2]`: straight lines from the origin to each endpoint."""
    fraction = np.arange(1, steps + 1) / steps
    return np.array(endpoints, np.float64)[None, :, None] * fraction[None, None, :, None]


def test_two_identical_members_fuse_into_the_member():
    modes = straight_modes([(10, 0), (0, 10), (-10, 0)])
    probabilities = np.array([[0.5, 0.3, 0.2]])
    pooled = np.concatenate([modes, modes], axis=1)
    weights = np.concatenate([probabilities, probabilities], axis=1) / 2
    fused, fused_probabilities = fuse_modes(pooled, weights, num_modes=3)
    np.testing.assert_allclose(fused, modes)
    np.testing.assert_allclose(fused_probabilities, probabilities)


def test_modes_within_the_radius_average_by_probability_and_far_ones_stay():
    # member A and B agree on a mode near (10, 0) (1 m apart) and each has a mode of its own far away
    a = straight_modes([(10, 0), (0, 30)])
    b = straight_modes([(10, 1), (0, -30)])
    pooled = np.concatenate([a, b], axis=1)
    weights = np.array([[0.6, 0.4, 0.2, 0.8]]) / 2
    fused, probabilities = fuse_modes(pooled, weights, num_modes=2, radius=2.0)
    # seeds: (0, -30) (0.4), then (10, 0) (0.3; (10, 1) lies within 2 m of it); (0, 30) joins the nearer, (10, 0)
    assert probabilities.sum() == pytest.approx(1.0)
    near = np.argmin(np.linalg.norm(fused[0, :, -1] - [10, 0], axis=-1))
    assert probabilities[0, 1 - near] == pytest.approx(0.4)
    np.testing.assert_allclose(fused[0, 1 - near, -1], [0, -30])
    members = np.array([[10, 0], [10, 1], [0, 30]])
    expected = (members * np.array([0.3, 0.1, 0.2])[:, None]).sum(0) / 0.6
    np.testing.assert_allclose(fused[0, near, -1], expected)
    assert probabilities[0, near] == pytest.approx(0.6)


def test_a_pool_inside_one_radius_still_gives_k_modes():
    pooled = straight_modes([(10, 0), (10.5, 0), (10, 0.5), (10.2, 0.2)])
    weights = np.full((1, 4), 0.25)
    fused, probabilities = fuse_modes(pooled, weights, num_modes=3, radius=2.0)
    assert fused.shape == (1, 3, 5, 2) and probabilities.shape == (1, 3)
    assert probabilities.sum() == pytest.approx(1.0)
    assert np.isfinite(fused).all()


def test_fusion_needs_as_many_pooled_modes_as_it_returns():
    with pytest.raises(ValueError, match="2 pooled modes cannot give 3"):
        fuse_modes(straight_modes([(1, 0), (0, 1)]), np.full((1, 2), 0.5), num_modes=3)


class FixedMember:
    """A stand-in member: a fixed prediction (`DLEnsemble` reads `model_cfg.num_modes` and `predict`)."""

    def __init__(self, prediction: Prediction) -> None:
        self.prediction = prediction
        self.model_cfg = type("Cfg", (), {"num_modes": prediction.num_modes})()

    def predict(self, scenes: list) -> Prediction:
        return self.prediction


def prediction(agent_index: list[int], offset: float = 0.0) -> Prediction:
    n = len(agent_index)
    trajectories = np.repeat(straight_modes([(10, 0), (0, 10)]), n, axis=0) + offset
    return Prediction(
        trajectories=trajectories.astype(np.float32),
        probabilities=np.full((n, 2), 0.5, np.float32),
        scene_index=np.zeros(n, np.int64),
        agent_index=np.array(agent_index, np.int64),
    )


def test_the_ensemble_fuses_its_members_row_by_row():
    ensemble = DLEnsemble([FixedMember(prediction([0, 1])), FixedMember(prediction([0, 1], offset=0.5))])
    fused = ensemble.predict([])
    assert fused.trajectories.shape == (2, 2, 5, 2)
    np.testing.assert_array_equal(fused.agent_index, [0, 1])
    np.testing.assert_allclose(np.sort(fused.trajectories[0, :, -1, 0]), [0.25, 10.25], rtol=1e-6)


def test_the_ensemble_refuses_members_that_predict_other_agents():
    with pytest.raises(ValueError, match="different agents"):
        DLEnsemble([FixedMember(prediction([0, 1])), FixedMember(prediction([0, 2]))]).predict([])
    with pytest.raises(ValueError, match="two members or more"):
        DLEnsemble([FixedMember(prediction([0]))])
