import numpy as np
import pytest

from hybrid.core.validation import ConfigError
from hybrid.rl import reward
from hybrid.rl.config import RewardConfig


def test_goal_reward_is_a_gaussian_heat_boosted_at_the_key_step():
    cfg = RewardConfig(goal_sigma=2.0, key_step_bonus=3.0)
    goal = np.zeros((3, 2))
    position = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 20.0]])
    heat = reward.goal_reward(position, goal, False, cfg)
    np.testing.assert_allclose(heat, [1.0, np.exp(-0.5), np.exp(-50.0)], rtol=1e-5)
    np.testing.assert_allclose(reward.goal_reward(position, goal, True, cfg), 3.0 * heat, rtol=1e-6)


def test_goal_path_runs_linearly_in_time_through_each_key_position():
    start = np.array([[0.0, 0.0]])
    keys = np.array([[[10.0, 0.0], [10.0, 10.0]]])
    path = reward.goal_path(start, keys, np.array([10, 20]))
    assert path.shape == (1, 20, 2)
    np.testing.assert_allclose(path[0, [0, 4, 9, 14, 19]], [[1, 0], [5, 0], [10, 0], [10, 5], [10, 10]], atol=1e-6)


def test_printed_goal_pays_for_arriving_early_and_the_time_aware_goal_does_not():
    """Key at x = 10 m at step 10: one agent moves 1 m per step, the other gets there at step 5 and waits."""
    cfg = RewardConfig(goal_sigma=2.0)
    key_steps = np.array([10])
    keys = np.array([[[10.0, 0.0]]])
    step = np.arange(1, 11, dtype=np.float64)
    on_time = np.stack([step, np.zeros(10)], axis=-1)
    early = np.stack([np.minimum(2 * step, 10.0), np.zeros(10)], axis=-1)
    at_key = step == 10
    path = reward.goal_path(np.zeros((1, 2)), keys, key_steps)[0]

    def goal_return(trajectory: np.ndarray, centre: np.ndarray) -> float:
        return float(reward.goal_reward(trajectory, centre, at_key, cfg).sum())

    key_centre = np.repeat(keys[0], 10, axis=0)
    assert goal_return(early, key_centre) > goal_return(on_time, key_centre)
    assert goal_return(on_time, path) > goal_return(early, path)


def test_smooth_penalty_grows_with_the_action_and_literal_form_rewards_it():
    penalty = RewardConfig(smooth_form="penalty", smooth_sigma_accel=2.0, smooth_sigma_steer=0.05)
    literal = RewardConfig(smooth_form="literal", smooth_sigma_accel=2.0, smooth_sigma_steer=0.05)
    accel = np.array([0.0, 1.0, 4.0, 100.0])
    steer = np.array([0.0, 0.02, 0.1, 10.0])
    smooth = reward.smooth_reward(accel, steer, penalty)
    assert smooth[0] == 0.0 and smooth[-1] == pytest.approx(-1.0)
    assert np.all(np.diff(smooth) < 0)
    expected_one = -0.5 * ((1 - np.exp(-1 / 8)) + (1 - np.exp(-(0.02**2) / (2 * 0.05**2))))
    assert smooth[1] == pytest.approx(expected_one, rel=1e-5)
    printed = reward.smooth_reward(accel, steer, literal)
    assert printed[0] == pytest.approx(-1.0) and printed[-1] == pytest.approx(0.0)
    assert np.all(np.diff(printed) > 0)  # as printed, larger actions earn more
    np.testing.assert_allclose(printed, -1.0 - smooth, atol=1e-6)  # the two forms mirror each other


def test_distances_to_agents_and_segments():
    points = np.array([[0.0, 0.0], [5.0, 1.0]])
    others = np.array([[[3.0, 4.0], [0.5, 0.0]], [[5.0, 2.0], [5.0, 1.5]]])
    valid = np.array([[True, False], [True, True]])
    np.testing.assert_allclose(reward.min_distance_to_points(points, others, valid), [5.0, 0.5])
    start = np.array([[[-1.0, 2.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]])
    end = np.array([[[1.0, 2.0], [0.0, 0.0]], [[3.0, 0.0], [0.0, 0.0]]])
    distance = reward.min_distance_to_segments(points, start, end, np.array([[True, False], [True, False]]))
    np.testing.assert_allclose(distance, [2.0, np.hypot(2.0, 1.0)])
    assert np.isinf(reward.min_distance_to_segments(points, start, end, np.zeros((2, 2), bool))).all()


def test_collision_total_and_team_reward():
    cfg = RewardConfig(d_collision=1.0, alpha=0.6)
    np.testing.assert_array_equal(reward.collision_reward(np.array([0.5, 1.5, np.inf]), cfg), [-1.0, 0.0, 0.0])
    terms = {"goal": np.array([1.0]), "smooth": np.array([-0.5]), "collision": np.array([-1.0])}
    assert reward.total_reward(terms, cfg)[0] == pytest.approx(0.6 - 0.05 - 0.5)
    # the weights pick the terms: a term left out of them does not count
    only_goal = RewardConfig(weights={"goal": 2.0})
    assert reward.total_reward(terms, only_goal)[0] == pytest.approx(2.0)
    own = np.array([1.0, 0.0, 5.0])
    team = reward.team_reward(own, np.array([0, 0, 1]), 2, cfg)
    np.testing.assert_allclose(team, [0.6 + 0.4 * 0.5, 0.4 * 0.5, 5.0])


def test_goal_spline_leaves_the_start_at_its_velocity_and_passes_every_key():
    start = np.array([[0.0, 0.0], [5.0, 1.0]])
    velocity = np.array([[1.0, 0.0], [0.0, 0.5]])  # m per step
    keys = np.array([[[10.0, 0.0], [20.0, 5.0]], [[5.0, 6.0], [8.0, 10.0]]])
    steps = np.array([10, 20])
    path = reward.goal_spline(start, velocity, keys, steps)
    assert path.shape == (2, 20, 2)
    np.testing.assert_allclose(path[:, [9, 19]], keys, atol=1e-5)
    np.testing.assert_allclose(path[:, 0] - start, velocity, atol=0.05)  # first step ≈ the start velocity
    # on a straight, constant-speed future the spline is that future, as the linear path is
    straight = reward.goal_spline(
        np.zeros((1, 2)), np.array([[1.0, 0.0]]), np.array([[[10.0, 0.0], [20.0, 0.0]]]), steps
    )
    np.testing.assert_allclose(
        straight, reward.goal_path(np.zeros((1, 2)), np.array([[[10.0, 0.0], [20.0, 0.0]]]), steps), atol=1e-5
    )


def test_reward_weights_accept_registered_terms_only_and_names_are_not_taken_twice():
    with pytest.raises(ConfigError, match=r"reward\.weights.*'speed'.*\['goal', 'smooth', 'collision'"):
        reward.check_weights(RewardConfig(weights={"goal": 0.6, "speed": 0.1}))
    with pytest.raises(ConfigError, match=r"reward\.weights\.smooth"):
        RewardConfig(weights={"goal": 0.6, "smooth": -0.1})
    with pytest.raises(ConfigError, match=r"reward\.weights"):
        RewardConfig(weights={})
    for taken in ("goal", "total"):
        with pytest.raises(ValueError, match=taken):
            reward.reward_term(taken)(reward.goal_term)
