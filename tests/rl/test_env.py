import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecCheckNan

from hybrid.data.config import SyntheticConfig
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.rl import reward as rewards
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv, motion_size
from hybrid.rl.pool import build_pool
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.rl.tracker import KeyTracker
from tests.rl.scenes import DT, make_scene, road_lanes, road_scene

RL = RLConfig()
ENV = EnvConfig()
REWARD = RewardConfig()


def _env(scenes, num_envs=None, shuffle=False, env_cfg=ENV, seed=0, reward_cfg=REWARD):
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    pool = build_pool(scenes, keys, env_cfg, RL)
    count = int(pool.num_agents.sum()) if num_envs is None else num_envs
    return SubSceneVecEnv(pool, env_cfg, reward_cfg, RL.key_steps, DT, count, seed=seed, shuffle=shuffle)


def _in_space(env, observation, slot):
    return env.observation_space.contains({key: value[slot] for key, value in observation.items()})


def test_vec_env_contract_reset_step_and_auto_reset():
    env = VecCheckNan(_env([road_scene()], num_envs=12, shuffle=True), raise_exception=True)
    observation = env.reset()
    assert all(value.shape[0] == 12 for value in observation.values())
    assert all(_in_space(env, observation, slot) for slot in range(12))
    horizon = max(RL.key_steps)
    rng = np.random.default_rng(0)
    for step in range(1, horizon + 1):
        observation, reward, done, infos = env.step(rng.uniform(-1, 1, (12, 2)).astype(np.float32))
        assert reward.shape == (12,) and reward.dtype == np.float32 and done.shape == (12,)
        assert len(infos) == 12 and set(infos[0]) >= {"goal", "smooth", "collision"}
        assert done.all() == (step == horizon) and done.any() == (step == horizon)
    terminal = infos[0]["terminal_observation"]
    assert env.observation_space.contains(terminal)
    assert {"r", "l", "goal", "smooth", "collision"} <= set(infos[0]["episode"])
    assert infos[0]["episode"]["l"] == horizon
    # after the auto-reset every slot is back at the start: time left = first key step
    start_time = RL.key_steps[0] / horizon
    np.testing.assert_allclose(observation["motion"][:, 6], start_time, rtol=1e-6)
    np.testing.assert_allclose(terminal["motion"][6], 0.0, atol=1e-6)
    assert env.render_mode is None and env.get_attr("render_mode") == [None] * 12


def test_advance_then_observe_is_step_without_the_bookkeeping():
    """What evaluation rollouts call (`advance`, then `observe` while steps remain) gives `step`'s rewards,
    states and observations; after the last step nothing is reset."""
    stepped, advanced = _env([road_scene()]), _env([road_scene()])
    stepped.reset(), advanced.reset()
    rng = np.random.default_rng(1)
    horizon = max(RL.key_steps)
    for step in range(1, horizon + 1):
        actions = rng.uniform(-1, 1, (stepped.num_envs, 2)).astype(np.float32)
        observation, reward, _, _ = stepped.step(actions)
        np.testing.assert_array_equal(advanced.advance(actions), reward)
        np.testing.assert_array_equal(advanced.last_positions, stepped.last_positions)
        assert list(advanced.last_terms) == list(stepped.last_terms)
        for name, values in advanced.last_terms.items():
            np.testing.assert_array_equal(values, stepped.last_terms[name])
        if step < horizon:
            for key, value in advanced.observe().items():
                np.testing.assert_array_equal(value, observation[key])
    assert advanced.t == horizon and stepped.t == 0  # `step` auto-reset, `advance` did not


def test_seeded_packing_is_reproducible_and_fills_every_slot():
    first, second = _env([road_scene()], 10, True, seed=7), _env([road_scene()], 10, True, seed=7)
    np.testing.assert_array_equal(first.reset()["motion"], second.reset()["motion"])

    def packings(env, resets: int = 4) -> list[list[int]]:
        return [(env.reset(), env.slot_pool.tolist())[1] for _ in range(resets)]

    assert packings(first) == packings(second)
    # another seed draws other packings: the seed is what decides them
    assert packings(_env([road_scene()], 10, True, seed=8)) != packings(_env([road_scene()], 10, True, seed=7))
    assert len(first.slot_group) == 10 and (first.pool.num_agents[first.slot_pool] > first.slot_member).all()


def test_padding_is_zero_and_masked():
    env = _env([road_scene()])
    observation = env.reset()
    lanes_mask, agents_mask = observation["lanes_mask"] > 0.5, observation["agents_mask"] > 0.5
    assert not observation["lanes"][~lanes_mask].any() and not observation["agents"][~agents_mask].any()
    sizes = env.pool.num_agents[env.slot_pool]
    np.testing.assert_array_equal(agents_mask.sum(axis=1), sizes - 1)  # every other member, never itself


def test_other_groups_never_influence_a_groups_observations_or_rewards():
    scene = road_scene()
    other = make_scene(np.array([[20.0, 0.5], [22.0, 0.5]]), np.array([[5.0, 0.0], [5.0, 0.0]]), road_lanes(), "b")
    alone, together = _env([scene]), _env([scene, other])
    count = alone.num_envs
    actions = np.random.default_rng(1).uniform(-1, 1, (together.num_envs, 2)).astype(np.float32)
    observed_alone, observed_together = alone.reset(), together.reset()
    for _ in range(5):
        for key in observed_alone:
            np.testing.assert_allclose(observed_alone[key], observed_together[key][:count], atol=1e-6)
        observed_alone, reward_alone, _, _ = alone.step(actions[:count])
        observed_together, reward_together, _, _ = together.step(actions)
        np.testing.assert_allclose(reward_alone, reward_together[:count], atol=1e-6)


def test_collision_with_agents_and_road_boundary():
    # two agents 0.5 m apart; one 0.75 m from the kerb of lane 0 (right boundary at y = -1.75)
    start = np.array([[10.0, 0.0], [10.5, 0.0], [30.0, -1.0], [50.0, 0.0]])
    scene = make_scene(start, np.tile([[8.0, 0.0]], (4, 1)), road_lanes())
    env = _env([scene])
    env.reset()
    env.step(np.zeros((env.num_envs, 2), np.float32))
    rows = env.pool.rows[env.slot_pool, env.slot_member]
    collision = np.empty(4)
    collision[rows] = env.last_terms["collision"]
    np.testing.assert_array_equal(collision, [-1.0, -1.0, -1.0, 0.0])


def test_printed_goal_switches_after_each_key_step_and_is_boosted_there():
    scene = make_scene(np.array([[10.0, 0.0]]), np.array([[10.0, 0.0]]), road_lanes())
    env = _env([scene], reward_cfg=RewardConfig(goal_form="key", goal_sigma=5.0))
    env.reset()
    goals = []
    for _ in range(max(RL.key_steps)):
        env.step(np.zeros((1, 2), np.float32))  # the bicycle keeps 10 m/s: exactly on the true future
        goals.append(env.last_terms["goal"][0])
    goals = np.array(goals)
    key_index = np.array(RL.key_steps) - 1
    np.testing.assert_allclose(goals[key_index], REWARD.key_step_bonus, rtol=1e-4)
    assert goals[key_index[0] + 1] < 0.25 < goals[key_index[1] - 1]  # the next goal is 9 m away: heat restarts low
    assert np.all(np.diff(goals[: key_index[0]]) > 0)


def test_interpolated_goal_pays_full_heat_on_the_timed_path_and_less_for_arriving_early():
    scene = make_scene(np.array([[10.0, 0.0]]), np.array([[10.0, 0.0]]), road_lanes())
    on_time = _env([scene], reward_cfg=RewardConfig(goal_form="interpolated"))
    early = _env([scene], reward_cfg=RewardConfig(goal_form="interpolated"))
    on_time.reset(), early.reset()
    key_index = np.array(RL.key_steps) - 1
    for step in range(max(RL.key_steps)):
        on_time.step(np.zeros((1, 2), np.float32))  # 10 m/s: exactly on the true future, so on the path
        early.step(np.array([[0.0, 1.0]], np.float32))  # speeding up: ahead of the path
        expected = REWARD.key_step_bonus if step in key_index else 1.0
        assert on_time.last_terms["goal"][0] == pytest.approx(expected, rel=1e-4)
        assert early.last_terms["goal"][0] < on_time.last_terms["goal"][0]


@pytest.mark.parametrize(("goal_form", "metres_ahead"), [("interpolated", 1.0), ("key", 10.0)])
def test_motion_state_shows_the_heat_map_centre_the_next_step_is_scored_against(goal_form, metres_ahead):
    scene = make_scene(np.array([[10.0, 0.0]]), np.array([[10.0, 0.0]]), road_lanes())
    env = _env([scene], reward_cfg=RewardConfig(goal_form=goal_form))
    step_scale = ENV.max_speed * DT
    observation = env.reset()
    np.testing.assert_allclose(observation["motion"][0, 11:13], [metres_ahead / step_scale, 0.0], atol=1e-5)
    observation, _, _, _ = env.step(np.zeros((1, 2), np.float32))  # 10 m/s: 1 m along the true future
    ahead = 1.0 if goal_form == "interpolated" else metres_ahead - 1.0
    np.testing.assert_allclose(observation["motion"][0, 11:13], [ahead / step_scale, 0.0], atol=1e-5)


@pytest.mark.parametrize("kinematics", [True, False])
def test_both_vehicle_models_track_the_true_future_with_zero_action(kinematics):
    scene = make_scene(np.array([[10.0, 0.0]]), np.array([[10.0, 0.0]]), road_lanes())
    env = _env([scene], env_cfg=EnvConfig(kinematics=kinematics))
    env.reset()
    for _ in range(10):
        env.step(np.zeros((1, 2), np.float32))
    np.testing.assert_allclose(env.last_positions[0], [20.0, 0.0], atol=1e-3)


def test_a_group_larger_than_the_observation_shows_each_agent_its_nearest_mates():
    # five agents in a row on lane 0, 2 m apart: one group; the observation holds two mates
    start = np.array([[10.0, 0.0], [12.0, 0.0], [14.0, 0.0], [16.0, 0.0], [18.0, 0.0]])
    scene = make_scene(start, np.tile([[8.0, 0.0]], (5, 1)), road_lanes())
    env_cfg = EnvConfig(max_agents=2, max_lanes=1)
    env = _env([scene], env_cfg=env_cfg)
    assert len(env.pool) == 1 and env.pool.num_agents[0] == 5
    observation = env.reset()
    assert observation["agents"].shape[1:] == (2, 6) and observation["lanes"].shape[1] == 1
    rows = env.pool.rows[env.slot_pool, env.slot_member]
    middle = int(np.flatnonzero(rows == 2)[0])
    # the middle agent sees the agents 2 m ahead and behind, never itself or the farther ones
    seen = observation["agents"][middle, :, 0] * env_cfg.position_scale
    np.testing.assert_allclose(np.sort(seen), [-2.0, 2.0], atol=1e-4)
    assert (observation["agents_mask"] == 1.0).all()
    # every agent observes lane 0, the group lane nearest its own start and keys
    np.testing.assert_allclose(observation["lanes"][:, 0, :, 2], 1.0, atol=1e-5)  # traffic direction along +x


def test_reward_weights_each_term_then_mixes_own_and_group_mean():
    # unequal weights and α, and a collision distance at which the road scene's agents collide, so a swapped
    # weight, a missing term or a mean over the wrong agents changes the reward
    weights = {"goal": 0.3, "smooth": 0.7, "collision": 0.9}
    alpha = 0.25
    cfg = RewardConfig(weights=weights, alpha=alpha, d_collision=1.5)
    env = _env([road_scene()], reward_cfg=cfg)
    env.reset()
    groups = env.slot_group
    assert np.bincount(groups).max() >= 3  # several agents in one group
    rng = np.random.default_rng(2)
    seen_collision = False
    for _ in range(5):
        _, reward, _, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
        own = np.array([sum(weights[name] * info[name] for name in weights) for info in infos])
        group_mean = np.array([own[groups == g].mean() for g in groups])
        np.testing.assert_allclose(reward, alpha * own + (1 - alpha) * group_mean, rtol=1e-5, atol=1e-6)
        terms = {name: np.array([info[name] for info in infos]) for name in weights}
        np.testing.assert_array_equal(terms["goal"], env.last_terms["goal"])
        assert (terms["goal"] != 0).all() and (terms["smooth"] != 0).all()
        seen_collision |= bool((terms["collision"] != 0).any() and (terms["collision"] == 0).any())
    assert seen_collision  # some agents collide and others do not


def _residual_env(scenes, reward_cfg=REWARD, env_cfg=ENV, **policy):
    keys = ground_truth_key_positions(scenes, RL.key_steps)
    pool = build_pool(scenes, keys, env_cfg, RL)
    count = int(pool.num_agents.sum())
    cfg = PolicyConfig(action="residual", **policy)
    return SubSceneVecEnv(pool, env_cfg, reward_cfg, RL.key_steps, DT, count, 0, shuffle=False, policy_cfg=cfg)


def _turning_scene():
    """Two agents whose true futures bend (a constant yaw rate), so the controller has work to do."""
    scene = make_scene(np.array([[10.0, 0.0], [10.0, -3.5]]), np.array([[8.0, 0.0], [6.0, 0.0]]), road_lanes())
    current, agents = scene.current_step, scene.agents
    for a in range(2):
        heading, position = 0.0, agents.position[a, current].astype(np.float64)
        for step in range(current + 1, agents.position.shape[1]):
            heading += 0.03
            position = position + DT * np.linalg.norm(agents.velocity[a, 0]) * np.array(
                [np.cos(heading), np.sin(heading)]
            )
            agents.position[a, step], agents.heading[a, step] = position, heading
    return scene


@pytest.mark.parametrize("goal_form", ["interpolated", "spline"])
def test_residual_action_with_zero_correction_is_the_tracker(goal_form):
    reward_cfg = RewardConfig(goal_form=goal_form)
    residual = _residual_env([_turning_scene()], reward_cfg=reward_cfg)
    direct = _env([_turning_scene()], reward_cfg=reward_cfg)
    residual.reset(), direct.reset()
    tracker = KeyTracker(ENV, TrackerConfig(), DT)
    for _ in range(max(RL.key_steps)):
        base = tracker.act(direct.state, direct.goal_centre, direct.t)  # the path the reward scores
        residual.step(np.zeros((residual.num_envs, 2), np.float32))
        direct.step(base)
        np.testing.assert_allclose(residual.last_positions, direct.last_positions, atol=1e-5)


def test_residual_correction_is_bounded_by_its_scale_and_needs_the_bicycle():
    env = _residual_env([_turning_scene()], residual_scale=0.25)
    env.reset()
    base = KeyTracker(ENV, TrackerConfig(), DT).act(env.state, env.goal_centre, env.t)
    executed = env.vehicle_action(np.full((env.num_envs, 2), 5.0, np.float32))  # clipped to 1 first
    np.testing.assert_allclose(executed, np.clip(base + 0.25, -1.0, 1.0), atol=1e-6)
    with pytest.raises(ValueError, match=r"env\.kinematics=true"):
        _residual_env([_turning_scene()], env_cfg=EnvConfig(kinematics=False))


@pytest.mark.parametrize("goal_form", ["interpolated", "spline"])
def test_tracker_alone_follows_a_bending_future_closely(goal_form):
    env = _residual_env([_turning_scene()], reward_cfg=RewardConfig(goal_form=goal_form))
    env.reset()
    errors = []
    for step in range(max(RL.key_steps)):
        env.step(np.zeros((env.num_envs, 2), np.float32))
        errors.append(np.linalg.norm(env.last_positions - env.goal_centre[:, step], axis=-1))
    assert np.max(errors) < 0.5
    assert env.state.speed.min() > 5.0  # it drives, rather than parking on the path's start


def test_lookahead_steps_show_the_path_further_ahead_in_the_agents_frame():
    scene = make_scene(np.array([[10.0, 0.0]]), np.array([[10.0, 0.0]]), road_lanes())
    env_cfg = EnvConfig(lookahead_steps=[1, 5, 40])
    env = _env([scene], env_cfg=env_cfg)
    observation = env.reset()
    assert observation["motion"].shape == (1, motion_size(env_cfg)) == (1, 17)
    assert env.observation_space.contains({key: value[0] for key, value in observation.items()})
    scale = ENV.max_speed * DT
    # 10 m/s along +x: 1 m and 5 m ahead; 40 steps is past the horizon, so the path's last point (30 m)
    np.testing.assert_allclose(
        observation["motion"][0, 11:17], [1 / scale, 0, 5 / (5 * scale), 0, 30 / (40 * scale), 0], atol=1e-5
    )


def test_traffic_lights_are_frozen_at_the_last_observed_step():
    from hybrid.data.scene import TrafficLight

    scene = road_scene()
    current = scene.current_step
    lights = scene.lanes.traffic_light
    lights[:] = TrafficLight.RED  # red while observed ...
    lights[:, current] = TrafficLight.GREEN  # ... green at the last observed step ...
    lights[:, current + 1 :] = TrafficLight.RED  # ... and red again in the future the policy must not see
    env = _env([scene])
    assert (env.pool.lane_passable[env.pool.lane_valid] == 1.0).all()
    observation = env.reset()
    for _ in range(max(RL.key_steps) - 1):
        valid = observation["lanes_mask"] > 0.5
        assert (observation["lanes"][valid][..., 6] == 1.0).all()  # passable: the green of the current step
        observation, *_ = env.step(np.zeros((env.num_envs, 2), np.float32))


@pytest.mark.parametrize("kinematics", [True, False])
def test_collision_term_over_the_near_boundary_equals_the_one_over_every_segment(kinematics):
    # full throttle and hard steering: the slots go as far as the action bounds let them, the case the
    # reach bound of SubSceneVecEnv._select_boundary must cover
    scenes = generate_scenes(SyntheticConfig(), 20, 30, 0.1, 6, 3)
    env = _env(scenes, env_cfg=EnvConfig(kinematics=kinematics))
    env.reset()
    rng = np.random.default_rng(0)
    near_collisions = 0
    for _ in range(RL.key_steps[-1]):
        actions = np.stack([rng.uniform(-1, 1, env.num_envs), np.ones(env.num_envs)], axis=-1).astype(np.float32)
        env.step(actions)
        if env.t == 0:  # the episode ended and the env repacked
            break
        position = env.state.position
        every = rewards.min_distance_to_segments(position, env.boundary_start, env.boundary_end, env.boundary_valid)
        near = rewards.min_distance_to_segments(
            position, env.near_boundary_start, env.near_boundary_end, env.near_boundary_valid
        )
        assert env.near_boundary_valid.shape[1] < env.boundary_valid.shape[1]
        np.testing.assert_array_equal(near < REWARD.d_collision, every < REWARD.d_collision)
        assert (near >= every).all()
        near_collisions += int((every < REWARD.d_collision).sum())
    assert near_collisions > 0
