import numpy as np

from hybrid.core.prediction import KeyPositions
from hybrid.data.scene import NO_LANE
from hybrid.rl.config import EnvConfig, RLConfig
from hybrid.rl.pool import build_pool
from hybrid.rl.subscene import divide, ground_truth_key_positions, lane_adjacency, pairs_together, partition
from tests.rl.scenes import road_lanes, road_scene


def _divided(scene, cfg=None):
    cfg = cfg or RLConfig()
    keys = ground_truth_key_positions([scene], cfg.key_steps)
    return keys, divide(scene, keys.agent_index, keys.calibrated[:, 0], cfg)


def test_ground_truth_key_positions_extrapolate_invalid_steps():
    scene = road_scene()
    valid = scene.agents.valid.copy()
    valid[0, scene.current_step + 15 :] = False  # agent 0 vanishes after future step 14
    # what a track stores after it ends is garbage: only the extrapolation can give the straight line
    position, velocity = scene.agents.position.copy(), scene.agents.velocity.copy()
    position[0, scene.current_step + 15 :] = [-500.0, 900.0]
    velocity[0, scene.current_step + 15 :] = [0.0, -30.0]
    fields = {"valid": valid, "position": position, "velocity": velocity}
    agents = scene.agents.__class__(**{**scene.agents.__dict__, **fields})
    scene = scene.__class__(**{**scene.__dict__, "agents": agents})
    keys = ground_truth_key_positions([scene], [10, 20, 30])
    assert keys.raw.shape == (5, 1, 3, 2) and keys.steps.tolist() == [10, 20, 30]
    np.testing.assert_allclose(keys.raw[1, 0], [[38, 3.5], [48, 3.5], [58, 3.5]], atol=1e-4)
    # constant velocity (10 m/s east) from the last valid future step keeps the straight line
    np.testing.assert_allclose(keys.raw[0, 0], [[40, 0], [50, 0], [60, 0]], atol=1e-4)
    np.testing.assert_array_equal(keys.probabilities, np.ones((5, 1)))


def test_key_lanes_follow_position_and_direction():
    _, subscenes = _divided(road_scene())
    np.testing.assert_array_equal(subscenes.key_lanes[:, 0], [0, 1, 3, 4, 0])
    assert subscenes.key_lanes[0, 2] in (0, 2)  # the end of lane 0 is the start of its successor


def test_sub_scenes_hold_connected_lanes_their_agents_and_interacting_agents():
    _, subscenes = _divided(road_scene())
    # agent 0: key lanes 0/2, neighbour lane 1 with agent 1, agent 4 on lane 0, agent 2 interacts (3.5 m)
    np.testing.assert_array_equal(subscenes.members[0], [True, True, True, False, True])
    assert subscenes.lanes[0, [0, 1, 2, 3]].all() and not subscenes.lanes[0, 4]
    # the far-away agent 3 is alone on its unconnected lane
    np.testing.assert_array_equal(subscenes.members[3], [False, False, False, True, False])
    np.testing.assert_array_equal(np.flatnonzero(subscenes.lanes[3]), [4])
    # a tiny interaction radius drops the westbound agent 2 from agent 4's sub-scene (no lane link)
    _, tight = _divided(road_scene(), RLConfig(interaction_radius=0.1))
    assert not tight.members[4, 2] and tight.members[4, 0]


def test_map_free_sub_scenes_are_made_of_interacting_agents():
    scene = road_scene()
    empty = scene.lanes.empty(scene.num_steps)
    scene = scene.__class__(**{**scene.__dict__, "lanes": empty, "drivable_area": None})
    _, subscenes = _divided(scene)
    assert subscenes.lanes.shape == (5, 0)
    assert (subscenes.key_lanes == NO_LANE).all()
    np.testing.assert_array_equal(subscenes.members[0], [True, True, True, False, False])  # 4 trails by 25 m


def test_lane_adjacency_is_symmetric_over_all_link_kinds():
    adjacency = lane_adjacency(type("S", (), {"lanes": road_lanes()})())
    assert adjacency[0, 1] and adjacency[1, 0] and adjacency[0, 2] and adjacency[2, 0]
    assert not adjacency[0, 3] and not adjacency[3].any() and not adjacency[4].any()


def test_partition_covers_every_agent_once_and_respects_the_cap():
    keys, subscenes = _divided(road_scene())
    groups = partition(subscenes, keys.calibrated[:, 0], max_agents=8)
    rows = np.concatenate([g.rows for g in groups])
    np.testing.assert_array_equal(np.sort(rows), np.arange(5))
    assert sorted(g.rows.tolist() for g in groups) == [[0, 1, 2, 4], [3]]
    np.testing.assert_array_equal(groups[0].lanes, [0, 1, 2, 3])
    capped = partition(subscenes, keys.calibrated[:, 0], max_agents=2)
    assert max(len(g.rows) for g in capped) == 2
    assert sorted(np.concatenate([g.rows for g in capped]).tolist()) == list(range(5))
    assert [0, 2] in [sorted(g.rows.tolist()) for g in capped]  # closest pair (3.5 m at step 30) merged first


def test_sub_scene_pairs_are_kept_together_up_to_the_group_cap():
    scene = road_scene()
    keys, subscenes = _divided(scene)
    whole = partition(subscenes, keys.calibrated[:, 0], max_agents=8)
    together, total = pairs_together(subscenes, whole)
    assert together == total and total > 0
    capped = partition(subscenes, keys.calibrated[:, 0], max_agents=2)
    split, same_total = pairs_together(subscenes, capped)
    assert same_total == total and split < total
    # the pool counts each (scene, joint sample) once, on its first group
    assert build_pool([scene], keys, EnvConfig(), RLConfig()).share_pairs_together == 1.0
    small = EnvConfig(max_agents=2, max_group_agents=2)
    assert build_pool([scene], keys, small, RLConfig()).share_pairs_together == split / total < 1.0


def test_pool_simulates_joint_samples_of_each_agents_rank_r_mode():
    scene = road_scene()
    truth = ground_truth_key_positions([scene], RLConfig().key_steps)
    shifted = truth.calibrated + np.array([0.0, 0.3], np.float32)  # a second, slightly different mode
    calibrated = np.concatenate([truth.calibrated, shifted], axis=1)  # [5, 2, n_key, 2]
    probabilities = np.tile(np.array([[0.3, 0.7]], np.float32), (5, 1))
    probabilities[0] = [0.8, 0.2]  # agent 0 prefers mode 0, everyone else mode 1
    keys = KeyPositions(calibrated, calibrated, probabilities, truth.scene_index, truth.agent_index, truth.steps)
    pool = build_pool([scene], keys, EnvConfig(), RLConfig(), ranks=[0])
    assert set(pool.rank.tolist()) == {0}
    for record in range(len(pool)):
        for member in range(pool.num_agents[record]):
            row = pool.rows[record, member]
            best = int(np.argmax(probabilities[row]))
            np.testing.assert_array_equal(pool.key_positions[record, member], calibrated[row, best])
