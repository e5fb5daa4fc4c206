import numpy as np
import pytest

from hybrid.core.prediction import Prediction
from hybrid.core.validation import ConfigError
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor
from hybrid.eval.config import EvalConfig
from hybrid.eval.evaluate import evaluate, evaluate_scenes, table_means
from tests.eval.scenes import make_scene, square_area, straight_tracks

NUM_OBSERVED, NUM_FUTURE, DT = 20, 30, 0.1
ALL_KEYS = [
    "minADE",
    "minFDE",
    "MR",
    "brier_minFDE",
    "DAC",
    "DAC_all",
    "collision_rate",
    "overlap_rate",
    "feasible_rate",
]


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
    for name in ("minADE", "minFDE", "MR", "brier_minFDE", "collision_rate", "overlap_rate"):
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
    results = evaluate(prediction, [with_map, map_free], EvalConfig(dac_agents="all"))
    assert results["DAC"] == pytest.approx(2 / 3) and results["DAC_all"] == results["DAC"]
    focal_only = evaluate(prediction, [with_map, map_free], EvalConfig())
    assert focal_only["DAC"] == 0.0  # the leaderboard's convention (the default): only the focal agent, which leaves
    assert focal_only["DAC_all"] == pytest.approx(2 / 3)
    assert "DAC" not in evaluate(LaneFollowingPredictor().predict([map_free]), [map_free], EvalConfig())


def test_collisions_and_overlaps_are_scored_on_joint_samples_by_probability_rank():
    tracks = three_agent_tracks()
    scene = make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False])
    exact = tracks[:, NUM_OBSERVED:]
    trajectories = np.repeat(exact[:, None], 2, axis=1)
    # agent 0 (focal): mode 0 exact (p 0.3), mode 1 shifted 5 m north (p 0.7): its rank-1 mode is mode 1
    trajectories[0, 1] = exact[0] + [0.0, 5.0]
    # agent 1 (10 m north of 0): mode 0 (p 0.6) 4.5 m south of its track, 0.5 m from agent 0's mode 1;
    # mode 1 (p 0.4) 9.8 m south, 0.2 m from agent 0's mode 0
    trajectories[1, 0] = exact[1] + [0.0, -4.5]
    trajectories[1, 1] = exact[1] + [0.0, -9.8]
    trajectories[..., 0] = exact[0, None, :, 0]  # every agent level with agent 0 at every step
    trajectories[2] = exact[2, None] + np.array([0.0, -50.0])  # agent 2 far away in both modes
    probabilities = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]], np.float32)
    prediction = Prediction(trajectories.astype(np.float32), probabilities, np.zeros(3, np.int64), np.arange(3))
    # joint sample 1: agent 0 mode 1 with agent 1 mode 0 (0.5 m apart); joint sample 2: mode 0 with mode 1 (0.2 m)
    results = evaluate(prediction, [scene], EvalConfig())
    assert results["collision_rate"] == pytest.approx(2 / 6)  # one colliding pair of three, in each sample
    assert results["overlap_rate"] == pytest.approx(1.0)  # the focal agent overlaps in both samples
    tight = evaluate(prediction, [scene], EvalConfig(collision_distance=0.3))
    assert tight["collision_rate"] == pytest.approx(1 / 6) and tight["overlap_rate"] == pytest.approx(0.5)
    # with uniform probabilities the samples pair modes by index (5.5 m and 4.8 m apart): nothing overlaps
    by_index = Prediction(prediction.trajectories, np.full((3, 2), 0.5, np.float32), *prediction_rows(3))
    uniform = evaluate(by_index, [scene], EvalConfig())
    assert uniform["overlap_rate"] == 0.0 and uniform["collision_rate"] == 0.0


def prediction_rows(count: int) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(count, np.int64), np.arange(count, dtype=np.int64)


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


def test_the_per_scene_table_holds_every_scene_and_its_means_are_the_logged_means():
    tracks = three_agent_tracks()
    valid = np.ones(tracks.shape[:2], bool)
    valid[0, -1] = False  # the focal agent of scene "unscored" cannot be scored: the scene keeps one empty row
    scenes = [
        make_scene(tracks, NUM_OBSERVED, DT, focal=[True, True, False], drivable_area=square_area(-21, 21)),
        make_scene(tracks, NUM_OBSERVED, DT, focal=[True, False, False], scene_id="map_free"),
        make_scene(tracks, NUM_OBSERVED, DT, valid=valid, focal=[True, False, False], scene_id="unscored"),
    ]
    prediction = ConstantVelocityPredictor().predict(scenes)
    means, table = evaluate_scenes(prediction, scenes, EvalConfig())
    assert means == evaluate(prediction, scenes, EvalConfig())
    assert table["scene_id"].tolist() == ["scene", "scene", "map_free", "unscored"]
    assert table["agent_id"].tolist() == ["agent0", "agent1", "agent0", ""]
    assert {"minADE", "minFDE", "miss", "brier_minFDE", "DAC", "n_DAC", "collision_rate", "n_collision_rate"} <= set(
        table.columns
    )
    assert np.isnan(table["minADE"].iloc[-1]) and not np.isnan(table["feasible_rate"].iloc[-1])
    assert np.isnan(table["DAC"].iloc[2]) and table["n_DAC"].iloc[2] == 0  # no map: no DAC, weight 0
    assert table["n_collision_rate"].iloc[0] == 3 * 6  # three agents: three pairs in each of 6 joint samples
    assert table["n_overlap_rate"].iloc[0] == 2 * 6 and table["n_overlap_rate"].iloc[2] == 6  # focal agents × samples
    recomputed = table_means(table)
    assert recomputed.keys() == means.keys()
    for name, value in means.items():
        assert recomputed[name] == pytest.approx(value, abs=1e-6), name
