import numpy as np
import pytest

from hybrid.core.prediction import joint_mode_order, joint_probabilities, joint_samples
from hybrid.eval import metrics
from tests.eval.scenes import square_area


def two_agents_two_modes():
    """Agent 0: mode 0 is best on both ADE and FDE. Agent 1: min-ADE mode != min-FDE mode."""
    ground_truth = np.array([[[1.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]])  # [N=2, F=2, 2]
    trajectories = np.array(
        [
            [[[1.0, 1.0], [2.0, 1.0]], [[1.0, 0.0], [2.0, 3.0]]],  # errors (1, 1) and (0, 3)
            [[[0.0, 0.5], [0.0, 2.5]], [[0.0, 2.0], [0.0, 2.0]]],  # errors (0.5, 2.5) and (2, 2)
        ]
    )
    probabilities = np.array([[0.4, 0.6], [0.9, 0.1]])
    return trajectories, ground_truth, probabilities


def test_ade_fde_by_hand():
    trajectories, ground_truth, _ = two_agents_two_modes()
    ade, fde = metrics.displacement_errors(trajectories, ground_truth, np.ones((2, 2), bool))
    np.testing.assert_allclose(ade, [[1.0, 1.5], [1.5, 2.0]])
    np.testing.assert_allclose(fde, [[1.0, 3.0], [2.5, 2.0]])


def test_accuracy_uses_the_min_fde_mode_for_ade_and_brier():
    trajectories, ground_truth, probabilities = two_agents_two_modes()
    ade, fde = metrics.displacement_errors(trajectories, ground_truth, np.ones((2, 2), bool))
    result = metrics.accuracy_metrics(ade, fde, probabilities, miss_threshold=2.0)
    # agent 1's best mode is mode 1 (FDE 2 < 2.5), so its minADE is 2.0, not the smaller 1.5
    assert result["minADE"] == pytest.approx((1.0 + 2.0) / 2)
    assert result["minFDE"] == pytest.approx((1.0 + 2.0) / 2)
    assert result["MR"] == 0.0  # FDE 2.0 is not more than 2.0
    assert result["brier_minFDE"] == pytest.approx(((1.0 + 0.6**2) + (2.0 + 0.9**2)) / 2)
    assert metrics.accuracy_metrics(ade, fde, probabilities, miss_threshold=1.5)["MR"] == 0.5


def test_masked_future_steps_are_not_scored():
    trajectories, ground_truth, _ = two_agents_two_modes()
    valid = np.array([[True, False], [True, True]])
    ground_truth[0, 1] = 0.0  # invalid steps hold zeros in a Scene
    ade, fde = metrics.displacement_errors(trajectories, ground_truth, valid)
    np.testing.assert_allclose(ade[0], [1.0, 0.0])  # only step 0 counts
    np.testing.assert_allclose(fde[0], [1.0, 0.0])  # the last valid step is step 0


def test_agents_without_a_valid_future_are_refused():
    trajectories, ground_truth, _ = two_agents_two_modes()
    with pytest.raises(ValueError, match="valid future step"):
        metrics.displacement_errors(trajectories, ground_truth, np.array([[False, False], [True, True]]))


def test_matches_av2_metrics_on_random_inputs():
    av2_metrics = pytest.importorskip("av2.datasets.motion_forecasting.eval.metrics")
    rng = np.random.default_rng(0)
    n, k, f = 20, 6, 30
    ground_truth = rng.normal(scale=5.0, size=(n, f, 2))
    trajectories = ground_truth[:, None] + rng.normal(scale=4.0, size=(n, k, f, 2))
    probabilities = rng.dirichlet(np.ones(k), size=n)
    ade, fde = metrics.displacement_errors(trajectories, ground_truth, np.ones((n, f), bool))
    result = metrics.accuracy_metrics(ade, fde, probabilities, miss_threshold=2.0)

    expected = {"minADE": [], "minFDE": [], "MR": [], "brier_minFDE": []}
    for i in range(n):
        agent_fde = av2_metrics.compute_fde(trajectories[i], ground_truth[i])
        best = int(np.argmin(agent_fde))
        expected["minADE"].append(av2_metrics.compute_ade(trajectories[i], ground_truth[i])[best])
        expected["minFDE"].append(agent_fde[best])
        expected["MR"].append(av2_metrics.compute_is_missed_prediction(trajectories[i], ground_truth[i], 2.0)[best])
        expected["brier_minFDE"].append(
            av2_metrics.compute_brier_fde(trajectories[i], ground_truth[i], probabilities[i])[best]
        )
    for name, values in expected.items():
        assert result[name] == pytest.approx(float(np.mean(values)), rel=1e-9), name
    assert 0.0 < result["MR"] < 1.0  # the inputs exercise both hits and misses


def test_dac_counts_a_mode_that_leaves_the_area():
    area = square_area(0.0, 10.0)
    steps = np.linspace(1.0, 9.0, 5)
    inside = np.stack([steps, np.full(5, 5.0)], axis=-1)
    leaving = np.stack([np.full(5, 5.0), steps + 3.0], axis=-1)  # ends at y = 12
    trajectories = np.stack([np.stack([inside, leaving]), np.stack([inside, inside])])  # [2, 2, 5, 2]
    np.testing.assert_allclose(metrics.mode_compliance(trajectories, area), [0.5, 1.0])
    assert metrics.drivable_area_compliance(trajectories, area) == pytest.approx(0.75)
    assert metrics.drivable_area_compliance(trajectories, None) is None


def test_two_agents_passing_within_half_a_metre_collide():
    time = np.arange(11, dtype=np.float64)
    eastbound = np.stack([time - 5.0, np.zeros(11)], axis=-1)
    westbound = np.stack([5.0 - time, np.full(11, 0.5)], axis=-1)  # meet at step 5, 0.5 m apart
    far = np.stack([time, np.full(11, 50.0)], axis=-1)
    assert metrics.colliding_pairs(np.stack([eastbound, westbound, far]), 1.0) == (1, 3)
    assert metrics.colliding_pairs(np.stack([eastbound, westbound]), 0.4) == (0, 1)
    # the same path at different times is no collision
    later = np.stack([time - 8.0, np.zeros(11)], axis=-1)
    assert metrics.colliding_pairs(np.stack([eastbound, later]), 1.0) == (0, 1)
    # pairs are pooled over scenes; a single agent contributes none
    rate = metrics.collision_rate(
        [np.stack([eastbound, westbound, far]), np.stack([far]), np.stack([eastbound, far])], 1.0
    )
    assert rate == pytest.approx(1 / 4)
    assert metrics.collision_rate([np.stack([far])], 1.0) is None


def test_top1_takes_the_most_probable_mode():
    trajectories = np.arange(2 * 3 * 4 * 2, dtype=np.float64).reshape(2, 3, 4, 2)
    probabilities = np.array([[0.2, 0.5, 0.3], [0.6, 0.1, 0.3]])
    top1 = metrics.top1_trajectories(trajectories, probabilities)
    np.testing.assert_array_equal(top1, trajectories[[0, 1], [1, 0]])


def test_joint_samples_take_each_agents_modes_in_probability_rank():
    trajectories = np.arange(3 * 3 * 1 * 2, dtype=np.float64).reshape(3, 3, 1, 2)
    probabilities = np.array([[0.2, 0.5, 0.3], [0.6, 0.1, 0.3], [0.4, 0.2, 0.4]])
    order = joint_mode_order(probabilities)
    np.testing.assert_array_equal(order, [[1, 2, 0], [0, 2, 1], [0, 2, 1]])  # a tie keeps the lower mode first
    joint = joint_samples(trajectories, probabilities)
    np.testing.assert_array_equal(joint[:, 0], metrics.top1_trajectories(trajectories, probabilities))
    np.testing.assert_array_equal(joint[0], trajectories[0, [1, 2, 0]])
    # one probability per joint sample: the focal agent's rank-r probability, else the normalised product
    np.testing.assert_allclose(joint_probabilities(probabilities, np.array([False, True, False])), [0.6, 0.3, 0.1])
    product = np.array([0.5 * 0.6 * 0.4, 0.3 * 0.3 * 0.4, 0.2 * 0.1 * 0.2])
    np.testing.assert_allclose(joint_probabilities(probabilities, np.zeros(3, bool)), product / product.sum())


def test_overlap_counts_joint_samples_where_the_focal_agent_meets_another_agent():
    time = np.arange(11, dtype=np.float64)
    focal = np.stack([time, np.zeros(11)], axis=-1)
    beside = np.stack([time, np.full(11, 0.6)], axis=-1)  # 0.6 m to its left at every step
    far = np.stack([time - 3.0, np.full(11, 30.0)], axis=-1)
    behind = np.stack([time - 3.0, np.zeros(11)], axis=-1)  # on its path, 3 m behind: no overlap
    # agent order [other, focal, other]; sample 0: the focal meets `beside`; sample 1: only `behind` is near
    joint = np.stack([np.stack([beside, behind]), np.stack([focal, focal]), np.stack([far, far])])  # [M=3, K=2, F, 2]
    is_focal = np.array([False, True, False])
    assert metrics.joint_overlap_counts(joint, is_focal, 1.0) == (1, 2)
    assert metrics.joint_overlap_counts(joint, is_focal, 0.5) == (0, 2)
    assert metrics.joint_overlap_counts(joint, is_focal, 3.5) == (2, 2)
    assert metrics.joint_overlap_counts(joint[1:2], is_focal[1:2], 10.0) == (0, 2)  # alone: never overlaps
    assert metrics.joint_overlap_counts(joint, np.zeros(3, bool), 1.0) == (0, 0)
    # collisions pool the pairs of every joint sample: sample 0 has (beside, focal), sample 1 (behind, focal) at 3.5 m
    assert metrics.joint_collision_counts(joint, 1.0) == (1, 6)
    assert metrics.joint_collision_counts(joint, 3.5) == (2, 6)
    assert metrics.pooled_rate([(1, 6), (0, 2)]) == pytest.approx(1 / 8) and metrics.pooled_rate([(0, 0)]) is None


def circle_track(radius: float, speed: float, num_future: int, dt: float) -> np.ndarray:
    """Left turn on a circle centred at (0, radius), starting at the origin heading +x."""
    angle = speed / radius * np.arange(1, num_future + 1) * dt
    return np.stack([radius * np.sin(angle), radius * (1.0 - np.cos(angle))], axis=-1)


def feasible(track: np.ndarray, velocity, min_curvature_speed: float = 1.0) -> bool:
    return bool(
        metrics.kinematic_feasibility(
            track[None, None],
            np.zeros((1, 2)),
            np.asarray(velocity, np.float64)[None],
            dt=0.1,
            max_curvature=0.3,
            max_acceleration=8.0,
            min_curvature_speed=min_curvature_speed,
        )[0, 0]
    )


def test_a_u_turn_breaks_the_curvature_limit_but_a_wide_turn_does_not():
    u_turn = circle_track(radius=2.0, speed=3.0, num_future=30, dt=0.1)  # curvature 0.5, lateral 4.5 m/s^2
    assert not feasible(u_turn, [3.0, 0.0])
    assert feasible(u_turn, [3.0, 0.0], min_curvature_speed=5.0)  # with curvature unchecked it passes
    wide = circle_track(radius=10.0, speed=3.0, num_future=30, dt=0.1)
    assert feasible(wide, [3.0, 0.0])


def test_a_sudden_stop_breaks_the_acceleration_limit():
    cruising = np.stack([np.arange(1, 31) * 1.0, np.zeros(30)], axis=-1)  # 10 m/s at dt 0.1
    assert feasible(cruising, [10.0, 0.0])
    stopped = np.where(np.arange(30)[:, None] < 10, cruising, cruising[9])  # halts within one step
    assert not feasible(stopped, [10.0, 0.0])
    assert not feasible(cruising, [0.0, 0.0])  # jumps from standstill to 10 m/s in one step


def test_curvature_is_ignored_at_walking_pace():
    zigzag = np.stack([np.arange(1, 31) * 0.05, 0.02 * (np.arange(1, 31) % 2)], axis=-1)  # 0.5 m/s
    assert feasible(zigzag, [0.5, 0.0])


def test_goal_reach_rate_counts_key_positions_within_the_radius_at_their_step():
    # one agent, two modes, four future steps, keys at the 1-based steps 2 and 4
    trajectories = np.array([[[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], np.zeros((4, 2))]])
    keys = np.array([[[[0.5, 1.8], [3.0, 2.5]], [[0.0, 2.0], [5.0, 0.0]]]])
    # distances at steps 2 and 4: mode 0 sqrt(0.25 + 3.24) = 1.87 and 2.5; mode 1 exactly 2.0 and 5.0
    # (at step 3 instead of 2, mode 0's first key would be 2.34 away)
    steps = np.array([2, 4])
    assert metrics.goal_reach_rate(trajectories, keys, steps, radius=2.0) == 0.5  # 1.87 and the boundary 2.0
    assert metrics.goal_reach_rate(trajectories, keys, steps, radius=2.6) == 0.75
    assert metrics.goal_reach_rate(trajectories, keys, steps, radius=1.0) == 0.0
