import itertools

import numpy as np
import pytest

from hybrid.core.prediction import KeyPositions
from hybrid.data.state import estimate_velocity
from hybrid.eval.baselines import (
    ConstantVelocityPredictor,
    LaneFollowingPredictor,
    SplinePredictor,
    spline_through_key_positions,
    travelled_distance,
)
from tests.eval.scenes import make_lanes, make_scene, straight_tracks

NUM_OBSERVED, NUM_FUTURE, DT = 20, 30, 0.1


def straight_scene(**kwargs):
    tracks = straight_tracks(np.array([[0.0, 0.0], [10.0, 5.0]]), np.array([[5.0, 1.0], [-2.0, 0.0]]), 50)
    return make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False], **kwargs), tracks


def test_constant_velocity_predicts_a_straight_line_agent_exactly():
    scene, tracks = straight_scene()
    prediction = ConstantVelocityPredictor().predict([scene])
    assert prediction.trajectories.shape == (2, 6, NUM_FUTURE, 2)
    np.testing.assert_allclose(prediction.trajectories[:, 0], tracks[:, NUM_OBSERVED:], atol=1e-4)
    np.testing.assert_allclose(prediction.probabilities, 1 / 6)
    np.testing.assert_array_equal(prediction.agent_index, [0, 1])
    # every profile stays on the line of motion of agent 0 (direction (5, 1))
    offsets = prediction.trajectories[0] - tracks[0, NUM_OBSERVED - 1]
    np.testing.assert_allclose(offsets[..., 0] - 5.0 * offsets[..., 1], 0.0, atol=1e-4)


def test_speed_profiles_scale_and_brake_without_reversing():
    scene, tracks = straight_scene()
    predictor = ConstantVelocityPredictor(num_modes=6)
    travelled = np.linalg.norm(predictor.predict([scene]).trajectories[1] - tracks[1, NUM_OBSERVED - 1], axis=-1)
    horizon = NUM_FUTURE * DT
    np.testing.assert_allclose(travelled[[0, 3, 4, 5], -1], np.array([1.0, 0.75, 1.3, 0.5]) * 2.0 * horizon, rtol=1e-4)
    # braking at 3 m/s^2 from 2 m/s stops after 2/3 s and 2/3 m, then stays put
    np.testing.assert_allclose(travelled[1, -1], 2.0**2 / (2 * 3.0), rtol=1e-4)
    assert np.all(np.diff(travelled[1]) >= -1e-6)
    np.testing.assert_allclose(travelled[2, -1], 2.0 * horizon + 0.5 * 2.0 * horizon**2, rtol=1e-4)
    with pytest.raises(ValueError, match="num_modes"):
        ConstantVelocityPredictor(num_modes=7)


def test_velocity_fit_ignores_missing_steps_and_averages_noise():
    time = np.arange(5) * DT
    positions = np.stack([3.0 * time, -time], axis=-1)[None].repeat(2, axis=0)
    valid = np.array([[True, False, True, False, True], [False, False, False, False, True]])
    velocity, fitted = estimate_velocity(positions, valid, DT)
    np.testing.assert_allclose(velocity[0], [3.0, -1.0])
    np.testing.assert_array_equal(fitted, [True, False])
    rng = np.random.default_rng(0)
    noisy = np.stack([10.0 * time, np.zeros(5)], axis=-1)[None] + rng.normal(scale=0.05, size=(2000, 5, 2))
    fit, _ = estimate_velocity(noisy, np.ones((2000, 5), bool), DT)
    last_step = (noisy[:, -1] - noisy[:, -2]) / DT
    assert fit[:, 0].std() < 0.5 * last_step[:, 0].std()


def quarter_circle(radius: float, num_points: int) -> np.ndarray:
    """Left turn centred at (0, radius) from the origin, heading +x at the start."""
    angle = np.linspace(0.0, np.pi / 2, num_points)
    return np.stack([radius * np.sin(angle), radius * (1.0 - np.cos(angle))], axis=-1)


def curved_lane_scene(speed: float = 5.0, radius: float = 20.0):
    """One agent driving straight along +x into a lane that curves left; the prediction must bend."""
    time = (np.arange(NUM_OBSERVED + NUM_FUTURE) - (NUM_OBSERVED - 1)) * DT
    observed = np.stack([speed * time, np.zeros_like(time)], axis=-1)[None]
    approach = np.stack([np.linspace(-20.0, 0.0, 50), np.zeros(50)], axis=-1)
    lanes = make_lanes([approach, quarter_circle(radius, 50)], [[1], []], NUM_OBSERVED + NUM_FUTURE)
    return make_scene(observed, NUM_OBSERVED, DT, focal=[True], lanes=lanes)


def test_lane_following_drives_every_speed_profile_along_a_curved_lane():
    radius, speed = 20.0, 5.0
    scene = curved_lane_scene(speed, radius)
    prediction = LaneFollowingPredictor().predict([scene])
    predictor = ConstantVelocityPredictor()
    time = np.arange(1, NUM_FUTURE + 1) * DT
    angle = travelled_distance(np.array([speed]), predictor.speed_factors, predictor.accelerations, time)[0] / radius
    on_circle = np.stack([radius * np.sin(angle), radius * (1.0 - np.cos(angle))], axis=-1)  # [K, F, 2]
    assert np.abs(prediction.trajectories[0] - on_circle).max() < 0.02
    constant_velocity = predictor.predict([scene]).trajectories[0, 0]
    assert np.linalg.norm(constant_velocity[-1] - on_circle[0, -1]) > 5.0


def test_lane_following_takes_every_branch_and_closes_the_lateral_offset():
    straight_on = np.stack([np.linspace(0.0, 30.0, 50), np.zeros(50)], axis=-1)
    turn_left = quarter_circle(15.0, 50)
    approach = np.stack([np.linspace(-20.0, 0.0, 50), np.zeros(50)], axis=-1)
    lanes = make_lanes([approach, straight_on, turn_left], [[1, 2], [], []], NUM_OBSERVED + NUM_FUTURE)
    time = (np.arange(NUM_OBSERVED + NUM_FUTURE) - (NUM_OBSERVED - 1)) * DT
    observed = np.stack([-5.0 + 5.0 * time, np.full_like(time, 0.8)], axis=-1)[None]  # 0.8 m left of centre
    scene = make_scene(observed, NUM_OBSERVED, DT, focal=[True], lanes=lanes)
    prediction = LaneFollowingPredictor(num_modes=3).predict([scene])
    ends = prediction.trajectories[0, :, -1].astype(np.float64)
    np.testing.assert_allclose(ends[0], [10.0, 0.0], atol=0.02)  # straight on, offset closed
    assert np.hypot(ends[1, 0], ends[1, 1] - 15.0) == pytest.approx(15.0, abs=0.02)  # on the left turn
    np.testing.assert_allclose(ends[2], [-5.0 + 5.0**2 / (2 * 3.0), 0.0], atol=0.02)  # braking to a stop on it
    np.testing.assert_allclose(prediction.trajectories[0, :, 0, 1], 0.8 * (1 - 1 / NUM_FUTURE), atol=1e-3)


def test_lane_following_without_a_map_or_against_the_lane_is_constant_velocity():
    scene, _ = straight_scene()
    np.testing.assert_array_equal(
        LaneFollowingPredictor().predict([scene]).trajectories,
        ConstantVelocityPredictor().predict([scene]).trajectories,
    )
    wrong_way = curved_lane_scene()
    reversed_lanes = make_lanes([np.array([[10.0, 0.0], [-20.0, 0.0]])], [[]], 50)  # heading -x
    wrong_way = make_scene(wrong_way.agents.position, NUM_OBSERVED, DT, focal=[True], lanes=reversed_lanes)
    np.testing.assert_array_equal(
        LaneFollowingPredictor().predict([wrong_way]).trajectories,
        ConstantVelocityPredictor().predict([wrong_way]).trajectories,
    )


def test_spline_reproduces_a_cubic_that_meets_its_boundary_conditions():
    # p(t) = p0 + v0 t + c t^2 + d t^3 with p''(T) = 2c + 6dT = 0 at the last key T = 3 s: the clamped-start,
    # natural-end spline through samples of p is p itself, and past T it goes straight on at p'(T)
    steps, last = np.array([10, 20, 30]), 3.0
    p0, v0, d = np.array([1.0, -2.0]), np.array([4.0, 0.5]), np.array([0.5, -0.2])
    c = -3.0 * d * last

    def cubic(t: np.ndarray) -> np.ndarray:
        t = t[:, None]
        return p0 + v0 * t + c * t**2 + d * t**3

    keys = cubic(steps * DT)[None, None]
    time = np.arange(1, 41) * DT
    expected = cubic(np.minimum(time, last)) + (time - np.minimum(time, last))[:, None] * (
        v0 + 2 * c * last + 3 * d * last**2
    )
    trajectories = spline_through_key_positions(p0[None], v0[None], keys, steps, 40, DT)
    np.testing.assert_allclose(trajectories[0, 0], expected, atol=1e-9)


def test_spline_is_a_twice_differentiable_piecewise_cubic_with_clamped_start_and_natural_end():
    # these conditions define the spline uniquely; each piece is recovered from its samples by an exact cubic fit
    rng = np.random.default_rng(1)
    n, k, steps = 3, 2, np.array([10, 20, 30])
    position, velocity = rng.normal(size=(n, 2)), rng.normal(scale=5.0, size=(n, 2))
    keys = position[:, None, None] + rng.normal(scale=10.0, size=(n, k, 3, 2))
    trajectories = spline_through_key_positions(position, velocity, keys, steps, NUM_FUTURE, DT)
    assert trajectories.shape == (n, k, NUM_FUTURE, 2)
    np.testing.assert_allclose(trajectories[:, :, steps - 1], keys, atol=1e-9)
    time = np.arange(NUM_FUTURE + 1) * DT
    knots = np.concatenate([[0], steps])
    for i in range(n):
        for m in range(k):
            path = np.concatenate([position[i][None], trajectories[i, m]])  # [F + 1, 2], step 0 = now
            for axis in range(2):
                pieces = []
                for lo, hi in itertools.pairwise(knots):
                    coefficients, residual, *_ = np.polyfit(time[lo : hi + 1], path[lo : hi + 1, axis], 3, full=True)
                    assert residual.sum() < 1e-12  # a cubic on each interval
                    pieces.append(np.poly1d(coefficients))
                assert np.polyder(pieces[0])(0.0) == pytest.approx(velocity[i, axis], abs=1e-6)  # clamped start
                assert np.polyder(pieces[-1], 2)(time[knots[-1]]) == pytest.approx(0.0, abs=1e-6)  # natural end
                for left, right, knot in zip(pieces[:-1], pieces[1:], knots[1:-1], strict=True):
                    for order in (1, 2):  # continuous slope and curvature at the inner keys
                        slopes = np.polyder(left, order)(time[knot]), np.polyder(right, order)(time[knot])
                        assert slopes[0] == pytest.approx(slopes[1], abs=1e-5)


def test_spline_continues_straight_past_the_last_key():
    keys = np.array([[[[5.0, 0.0], [10.0, 2.0]]]])
    trajectories = spline_through_key_positions(np.zeros((1, 2)), np.array([[5.0, 0.0]]), keys, [10, 20], 40, DT)
    tail = np.diff(trajectories[0, 0, 19:], axis=0)
    np.testing.assert_allclose(tail, tail[:1].repeat(len(tail), 0), atol=1e-9)
    with pytest.raises(ValueError, match="strictly increasing"):
        spline_through_key_positions(np.zeros((1, 2)), np.zeros((1, 2)), keys, [20, 10], 40, DT)


def test_spline_predictor_uses_the_key_positions_rows_and_probabilities():
    scene, tracks = straight_scene()
    steps = np.array([10, 20, 30])
    truth = tracks[:, NUM_OBSERVED - 1 + steps]  # [2, 3, 2]
    raw = np.stack([truth, truth + 1.0], axis=1)[::-1]  # rows in reverse agent order
    key_positions = KeyPositions(
        raw=raw,
        calibrated=raw - 1.0,
        probabilities=np.array([[0.7, 0.3], [0.4, 0.6]], np.float32),
        scene_index=np.zeros(2, np.int64),
        agent_index=np.array([1, 0]),
        steps=steps,
    )
    prediction = SplinePredictor(key_positions, calibrated=False).predict([scene])
    assert prediction.trajectories.shape == (2, 2, NUM_FUTURE, 2)
    np.testing.assert_array_equal(prediction.agent_index, [1, 0])
    np.testing.assert_array_equal(prediction.probabilities, key_positions.probabilities)
    # a constant-velocity agent with exact keys and its exact velocity is reproduced exactly
    np.testing.assert_allclose(prediction.trajectories[:, 0], tracks[::-1, NUM_OBSERVED:], atol=1e-4)
    calibrated = SplinePredictor(key_positions).predict([scene])
    np.testing.assert_allclose(calibrated.trajectories[:, 0, steps - 1], raw[:, 0] - 1.0, atol=1e-4)
