import numpy as np
import pytest

from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate
from hybrid.eval.prediction import Prediction
from hybrid.validation import ConfigError
from tests.eval.scenes import make_scene, square_area, straight_tracks

NUM_OBSERVED, NUM_FUTURE, DT = 20, 30, 0.1
ALL_KEYS = ["minADE", "minFDE", "MR", "brier_minFDE", "DAC", "collision_rate", "feasible_rate"]


def three_agent_tracks() -> np.ndarray:
    starts = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
    return straight_tracks(starts, np.array([[5.0, 0.0], [4.0, 0.0], [3.0, 0.0]]), NUM_OBSERVED + NUM_FUTURE, DT)


def prediction_from(trajectories: np.ndarray, scene_index, agent_index) -> Prediction:
    """A hand-made prediction with uniform probabilities over its modes."""
    n, k = trajectories.shape[:2]
    return Prediction(
        trajectories=trajectories.astype(np.float32),
        probabilities=np.full((n, k), 1.0 / k, np.float32),
        scene_index=np.asarray(scene_index, np.int64),
        agent_index=np.asarray(agent_index, np.int64),
    )


def test_an_exact_single_mode_predictor_scores_zero_error_and_full_compliance():
    scene = make_scene(
        three_agent_tracks(), NUM_OBSERVED, DT, focal=[True, False, False], drivable_area=square_area(-100, 100)
    )
    results = evaluate(ConstantVelocityPredictor(num_modes=1).predict([scene]), [scene], EvalConfig())
    assert list(results) == ALL_KEYS
    for name in ("minADE", "minFDE", "MR", "brier_minFDE", "collision_rate"):
        assert results[name] == pytest.approx(0.0, abs=1e-4), name
    assert results["DAC"] == 1.0
    assert results["feasible_rate"] == 1.0


def test_only_focal_agents_with_a_valid_final_step_are_scored():
    tracks = three_agent_tracks()
    valid = np.ones(tracks.shape[:2], bool)
    valid[1, -1] = False
    scene = make_scene(tracks, NUM_OBSERVED, DT, valid=valid, focal=[True, True, False])
    future = tracks[:, NUM_OBSERVED:]
    errors = np.array([1.0, 10.0, 100.0])  # agent 1 (final step missing) and agent 2 (not focal) must not count
    trajectories = (future + np.stack([np.zeros(3), errors], axis=-1)[:, None])[:, None]
    results = evaluate(prediction_from(trajectories, [0, 0, 0], [0, 1, 2]), [scene], EvalConfig())
    assert results["minADE"] == pytest.approx(1.0)
    assert results["minFDE"] == pytest.approx(1.0)
    assert "DAC" not in results


def test_dac_is_computed_over_the_scenes_that_have_a_map_only():
    tracks = three_agent_tracks()
    with_map = make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False], drivable_area=square_area(-21, 21))
    map_free = make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False], scene_id="map_free")
    # agent 0 reaches x = 24.5 and leaves the square; agents 1 and 2 (x <= 19.6) stay inside
    prediction = ConstantVelocityPredictor(num_modes=1).predict([with_map, map_free])
    results = evaluate(prediction, [with_map, map_free], EvalConfig())
    assert results["DAC"] == pytest.approx(2 / 3)
    focal_only = evaluate(prediction, [with_map, map_free], EvalConfig(dac_agents="focal"))
    assert focal_only["DAC"] == 0.0  # argoverse-api's convention: only the focal agent, which leaves
    assert "DAC" not in evaluate(LaneFollowingPredictor().predict([map_free]), [map_free], EvalConfig())


def test_collisions_pool_the_pairs_of_top1_predictions():
    tracks = three_agent_tracks()
    scene = make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False])
    trajectories = np.repeat(tracks[:, None, NUM_OBSERVED:], 2, axis=1)
    trajectories[1, 0] = trajectories[0, 0] + [0.0, 0.5]  # agent 1's most likely mode shadows agent 0
    trajectories[1, 1] = trajectories[0, 0] + [0.0, 0.2]
    prediction = prediction_from(trajectories, [0, 0, 0], [0, 1, 2])
    probabilities = np.array([[0.5, 0.5], [0.9, 0.1], [0.5, 0.5]], np.float32)
    prediction = Prediction(trajectories, probabilities, prediction.scene_index, prediction.agent_index)
    assert evaluate(prediction, [scene], EvalConfig())["collision_rate"] == pytest.approx(1 / 3)
    assert evaluate(prediction, [scene], EvalConfig(collision_distance=0.3))["collision_rate"] == 0.0


def test_bad_predictions_are_refused_with_a_reason():
    tracks = three_agent_tracks()
    scene = make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False])
    exact = tracks[:, None, NUM_OBSERVED:]
    with pytest.raises(ValueError, match=r"focal agents \['agent0'\] have no prediction"):
        evaluate(prediction_from(exact[1:], [0, 0], [1, 2]), [scene], EvalConfig())
    with pytest.raises(ValueError, match="predicted more than once"):
        evaluate(prediction_from(exact[[0, 0]], [0, 0], [0, 0]), [scene], EvalConfig())
    with pytest.raises(ValueError, match="non-finite"):
        evaluate(prediction_from(exact * np.nan, [0, 0, 0], [0, 1, 2]), [scene], EvalConfig())
    with pytest.raises(ValueError, match="num_future"):
        evaluate(prediction_from(exact[:, :, :10], [0, 0, 0], [0, 1, 2]), [scene], EvalConfig())
    valid = np.ones(tracks.shape[:2], bool)
    valid[0, -1] = False
    unscorable = make_scene(tracks, NUM_OBSERVED, DT, valid=valid, focal=[True, False, False])
    with pytest.raises(ValueError, match="valid final future step to score"):
        evaluate(prediction_from(exact, [0, 0, 0], [0, 1, 2]), [unscorable], EvalConfig())
    valid = np.ones(tracks.shape[:2], bool)
    valid[2, NUM_OBSERVED - 1] = False
    late = make_scene(tracks, NUM_OBSERVED, DT, valid=valid, focal=[True, False, False])
    with pytest.raises(ValueError, match="not observed at the current step"):
        evaluate(prediction_from(exact, [0, 0, 0], [0, 1, 2]), [late], EvalConfig())


def test_constant_velocity_speed_variants_jump_speed_and_are_flagged_infeasible():
    scene = make_scene(three_agent_tracks(), NUM_OBSERVED, DT, focal=[True, False, False])
    cfg = EvalConfig(max_acceleration=4.0)
    results = evaluate(ConstantVelocityPredictor().predict([scene]), [scene], cfg)
    # speed factors (1, 0.75, 1.3, 0.5) of modes 0, 3, 4, 5 jump from speed v to f * v at the handover. The start
    # velocity (fitted over 5 steps) refers to 2 steps before now, the first window's velocity to the middle of
    # the first `feasibility_stride` steps: feasible only while |1 - f| * v / gap <= 4 m/s^2; the braking
    # (3 m/s^2) and speeding-up (2 m/s^2) profiles pass
    gap = 2 * DT + cfg.feasibility_stride * DT / 2
    speeds, factors = np.array([5.0, 4.0, 3.0]), np.array([1.0, 0.75, 1.3, 0.5])
    jumps_ok = (np.abs(1 - factors)[None] * speeds[:, None] / gap <= cfg.max_acceleration).sum()
    assert jumps_ok == 10  # the case is not trivial: some jumps pass, some fail
    assert results["feasible_rate"] == pytest.approx((jumps_ok + 2 * 3) / 18)
    assert results["brier_minFDE"] == pytest.approx(results["minFDE"] + (1 - 1 / 6) ** 2, abs=1e-4)


def test_bad_eval_config_values_name_their_key():
    with pytest.raises(ConfigError, match=r"eval\.dac_agents"):
        EvalConfig(dac_agents="some")
    with pytest.raises(ConfigError, match=r"eval\.feasibility_stride"):
        EvalConfig(feasibility_stride=0)
