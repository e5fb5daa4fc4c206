"""One batched multi-agent environment for SB3: every slot is one agent of one simulated group.

All groups step together under the shared policy, vectorised with numpy over all slots. Groups are
packed into the `num_envs` slots back to back (the last one cut to fit), so no slot is padding.
Episodes run from the last observed step to the last key step and are synchronous over slots, so
the auto-reset samples a fresh packing from the pool for every slot at once. Each agent heads for
its key positions in order; the goal switches to the next one after each key step.

Observation (gymnasium Dict, everything in the agent's frame and divided by fixed scales):
  motion      (v, a_long, δ, yaw rate, s_goal, d_goal, time left to the goal, cos θ, sin θ, x, y,
              s_target, d_target, ...), with θ, x, y relative to the sub-scene frame (its first agent at the
              current step) and (s_target, d_target) the offset to the heat-map centre the step `o` ahead is
              scored against, for each `o` of `env.lookahead_steps` (default [1]: the next step; the current
              key for `goal_form=key`; the point of the timed path for `interpolated` and `spline`, which the
              paper's M_i does not show: without it the reward depends on where the agent started, which it
              cannot see);
  lanes       [lane, node] (x, y, traffic direction, left/right boundary offset, passable), + lanes_mask
              (one flag per lane: a lane's nodes are all real or all padding);
  agents      the other agents of the group (x, y, cos Δθ, sin Δθ, Δvx, Δvy), + agents_mask.
Padded entries are zero and masked.

A group may hold more agents than the observation's `env.max_agents` slots and more lanes than its
`env.max_lanes` (`env.max_group_agents`, `env.max_group_lanes`): each agent then observes, at every step,
its `max_agents` nearest group mates (in member order), and the `max_lanes` group lanes nearest its own
start and key positions (chosen once per episode). The collision term and the group mean of the reward
cover every member of the group and every road boundary of its lanes. A group within both sizes is
observed exactly as before: every mate in its member slot, every lane in the group's order.

Action: with `policy.action=direct` (the paper's) the policy's action is the vehicle's (steering, speed)
increment; with `residual` it is a correction, bounded by `policy.residual_scale`, added to the tracker's action
(`hybrid/rl/tracker.py`) along the path the goal reward scores (`tracked_path`: the time-aware centre, or the
linear key path for `goal_form=key`), so a zero correction is the tracker.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from hybrid.core.geometry import to_frame
from hybrid.rl import reward as rewards
from hybrid.rl import vehicle
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, TrackerConfig
from hybrid.rl.pool import EpisodePool
from hybrid.rl.tracker import KeyTracker

MOTION_FEATURES = 13  # with one look-ahead step (env.lookahead_steps = [1]); 2 more per further step
LANE_FEATURES = 7
AGENT_FEATURES = 6
# the road-boundary segments each slot can reach are re-selected every this many steps (`_select_boundary`)
BOUNDARY_WINDOW_STEPS = 10
_REACH_MARGIN = 0.5  # m, slack on the reach bound for float32 rounding
_LANE_WIDTH = 4.0  # m, scale of the lane-boundary offsets in the observation


def observation_space(cfg: EnvConfig) -> gym.spaces.Dict:
    def box(*shape: int) -> gym.spaces.Box:
        return gym.spaces.Box(-np.inf, np.inf, shape, np.float32)

    def mask(count: int) -> gym.spaces.Box:
        return gym.spaces.Box(0.0, 1.0, (count,), np.float32)

    return gym.spaces.Dict(
        {
            "motion": box(motion_size(cfg)),
            "lanes": box(cfg.max_lanes, cfg.points_per_lane, LANE_FEATURES),
            "lanes_mask": mask(cfg.max_lanes),
            "agents": box(cfg.max_agents, AGENT_FEATURES),
            "agents_mask": mask(cfg.max_agents),
        }
    )


def motion_size(cfg: EnvConfig) -> int:
    return MOTION_FEATURES + 2 * (len(cfg.lookahead_steps) - 1)


def action_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def lane_features(
    state: vehicle.VehicleState,
    node_position: np.ndarray,
    node_direction: np.ndarray,
    node_offset: np.ndarray,
    lane_passable: np.ndarray,
    lane_valid: np.ndarray,
    cfg: EnvConfig,
) -> np.ndarray:
    """[S, Lm, P, LANE_FEATURES] lane nodes in each agent's frame; `lane_passable` is [S, Lm] at this step."""
    cos, sin = np.cos(state.heading), np.sin(state.heading)
    features = np.empty((*node_position.shape[:-1], LANE_FEATURES), np.float32)
    features[..., 0:2] = to_frame(node_position - state.position[:, None, None], cos, sin) / cfg.position_scale
    features[..., 2:4] = to_frame(node_direction, cos, sin)
    features[..., 4:6] = node_offset / _LANE_WIDTH
    features[..., 6] = lane_passable[..., None]
    features *= lane_valid[..., None, None]
    return features


def agent_features(
    state: vehicle.VehicleState,
    other_position: np.ndarray,
    other_heading: np.ndarray,
    other_velocity: np.ndarray,
    other_valid: np.ndarray,
    cfg: EnvConfig,
) -> np.ndarray:
    """[S, A, AGENT_FEATURES] the other agents' states relative to each agent."""
    cos, sin = np.cos(state.heading), np.sin(state.heading)
    local = to_frame(other_position - state.position[:, None], cos, sin) / cfg.position_scale
    turn = other_heading - state.heading[:, None]
    velocity = to_frame(other_velocity - state.velocity[:, None], cos, sin) / cfg.max_speed
    features = np.concatenate([local, np.cos(turn)[..., None], np.sin(turn)[..., None], velocity], axis=-1)
    return (features * other_valid[..., None]).astype(np.float32)


def motion_features(
    state: vehicle.VehicleState,
    goal: np.ndarray,
    target: np.ndarray,
    time_left: float,
    reference: np.ndarray,
    horizon_time: float,
    dt: float,
    cfg: EnvConfig,
) -> np.ndarray:
    """[S, motion_size] the agent's own motion state, its current key goal and the heat-map centres `target`
    ([S, 2] the next step's, or [S, n, 2] one per `env.lookahead_steps`; see the module docstring)."""
    cos, sin = np.cos(state.heading), np.sin(state.heading)
    goal_local = to_frame(goal - state.position, cos, sin) / cfg.position_scale
    targets = target[:, None] if target.ndim == 2 else target
    offsets = np.asarray(cfg.lookahead_steps[: targets.shape[1]], np.float32)
    relative = to_frame(targets - state.position[:, None], cos, sin)  # [S, n, 2]
    scale = cfg.max_speed * dt * offsets[None, :, None]  # o steps at top speed
    target_local = (relative / scale).reshape(len(targets), -1)
    ref_cos, ref_sin = np.cos(reference[:, 2]), np.sin(reference[:, 2])
    position = to_frame(state.position - reference[:, :2], ref_cos, ref_sin) / cfg.position_scale
    heading = state.heading - reference[:, 2]
    count = state.speed.shape[0]
    return np.concatenate(
        [
            np.stack(
                [
                    state.speed / cfg.max_speed,
                    state.accel * dt / cfg.max_speed_increment,
                    state.steer / cfg.max_steer,
                    state.yaw_rate,
                ],
                axis=-1,
            ),
            goal_local,
            np.full((count, 1), time_left / horizon_time),
            np.cos(heading)[:, None],
            np.sin(heading)[:, None],
            position,
            target_local,
        ],
        axis=-1,
    ).astype(np.float32)


class SubSceneVecEnv(VecEnv):
    """SB3 VecEnv over `num_envs` agent slots packed with groups of an `EpisodePool`.

    `shuffle=True` (training) draws a random packing at every reset; `shuffle=False` (rollouts) lays
    the pool out in order and needs `num_envs` = the pool's agent count, so every agent is simulated
    exactly once per episode. `state` (the vehicles after `t` steps) and `key_path` [S, H, 2] (where each
    agent should be after each step: linear in time from its start through its keys) are what
    `hybrid.rl.tracker.KeyTracker.act` reads. After each step `last_positions` [S, 2], `last_velocities` [S, 2] and
    `last_terms` (each term of `reward.weights` by name → [S], before weighting) hold what happened, before any
    auto-reset; step infos and episode infos carry the same names.
    """

    render_mode = None

    def __init__(
        self,
        pool: EpisodePool,
        env_cfg: EnvConfig,
        reward_cfg: RewardConfig,
        key_steps: list[int],
        dt: float,
        num_envs: int,
        seed: int,
        shuffle: bool = True,
        policy_cfg: PolicyConfig | None = None,
        tracker_cfg: TrackerConfig | None = None,
    ) -> None:
        total = int(pool.num_agents.sum())
        if not shuffle and num_envs != total:
            raise ValueError(f"an in-order env needs num_envs = {total} (the pool's agents), got {num_envs}")
        if pool.key_positions.shape[1] != env_cfg.max_group_agents or pool.node_position.shape[1:3] != (
            env_cfg.max_group_lanes,
            env_cfg.points_per_lane,
        ):
            raise ValueError(
                "the pool was built with another env config (max_group_agents, max_group_lanes or points_per_lane)"
            )
        rewards.check_weights(reward_cfg)  # a RewardConfig built in code has not been through `to_config`
        self.pool, self.env_cfg, self.reward_cfg, self.dt, self.shuffle = pool, env_cfg, reward_cfg, dt, shuffle
        self.action_cfg = policy_cfg if policy_cfg is not None else PolicyConfig()
        self.tracker = None
        if self.action_cfg.action == "residual":
            if not env_cfg.kinematics:
                raise ValueError("policy.action=residual corrects the bicycle tracker: it needs env.kinematics=true")
            self.tracker = KeyTracker(env_cfg, tracker_cfg if tracker_cfg is not None else TrackerConfig(), dt)
        self.key_steps = np.asarray(key_steps, np.int64)
        self.horizon = int(self.key_steps.max())
        if pool.lane_passable.shape[-1] != self.horizon + 1:
            raise ValueError(f"the pool covers {pool.lane_passable.shape[-1] - 1} steps, key_steps need {self.horizon}")
        step = np.arange(1, self.horizon + 1)
        self.goal_of_step = np.searchsorted(self.key_steps, step)  # [H] goal index for episode step 1..H
        self.is_key_step = np.isin(step, self.key_steps)
        self._rng = np.random.default_rng(seed)
        self._actions = np.zeros((num_envs, 2), np.float32)
        super().__init__(num_envs, observation_space(env_cfg), action_space())

    # --- layout ---------------------------------------------------------------------------------

    def _pack(self) -> None:
        """Assign groups to slots: back to back, the last group cut to the slots left."""
        num_slots, sizes = self.num_envs, self.pool.num_agents
        if self.shuffle:
            repeats = -(-num_slots // int(sizes.sum()))
            order = np.concatenate([self._rng.permutation(len(sizes)) for _ in range(repeats)])
        else:
            order = np.arange(len(sizes))
        start = np.cumsum(sizes[order]) - sizes[order]
        order, start = order[start < num_slots], start[start < num_slots]
        count = np.minimum(sizes[order], num_slots - start)
        self.slot_group = np.repeat(np.arange(len(order)), count)  # [S] packed group of each slot
        self.slot_member = np.arange(num_slots) - np.repeat(start, count)  # [S] member index in its group
        self.slot_pool = order[self.slot_group]  # [S] pool record of each slot
        self.num_groups = len(order)
        group_slots = np.full((self.num_groups, self.pool.key_positions.shape[1]), -1)
        group_slots[self.slot_group, self.slot_member] = np.arange(num_slots)
        mates = group_slots[self.slot_group]  # [S, A_group] slot of every member of the slot's group
        self.mate_valid = (mates >= 0) & (mates != np.arange(num_slots)[:, None])
        self.mates = np.maximum(mates, 0)

        pool, record, member = self.pool, self.slot_pool, self.slot_member
        self.keys = pool.key_positions[record, member]  # [S, n_key, 2]
        self.reference = pool.reference[record]
        lanes = self._observed_lanes(pool.start_position[record, member])  # [S, Lm] lane of each observed slot
        self.node_position = pool.node_position[record[:, None], lanes]
        self.node_direction = pool.node_direction[record[:, None], lanes]
        self.node_offset = pool.node_offset[record[:, None], lanes]
        self.lane_passable = pool.lane_passable[record[:, None], lanes]
        self.lane_valid = pool.lane_valid[record[:, None], lanes]
        self.boundary_start = pool.boundary_start[record]
        self.boundary_end = pool.boundary_end[record]
        self.boundary_valid = pool.boundary_valid[record]
        # the time-aware key path: where each agent should be after each step (the tracker follows it)
        self.key_path = rewards.goal_path(pool.start_position[record, member], self.keys, self.key_steps)
        if self.reward_cfg.goal_form == "interpolated":
            self.goal_centre = self.key_path
        elif self.reward_cfg.goal_form == "spline":
            start_velocity = pool.start_velocity[record, member] * self.dt  # m per step: the spline runs in steps
            self.goal_centre = rewards.goal_spline(
                pool.start_position[record, member], start_velocity, self.keys, self.key_steps
            )
        else:
            self.goal_centre = self.keys[:, self.goal_of_step]  # [S, H, 2] the current key at each step
        # the residual action's tracker follows the path the reward scores (the key path for the printed form)
        self.tracked_path = self.key_path if self.reward_cfg.goal_form == "key" else self.goal_centre
        self.state = vehicle.initial_state(
            pool.start_position[record, member],
            pool.start_heading[record, member],
            pool.start_velocity[record, member],
            pool.start_yaw_rate[record, member],
            self.env_cfg,
        )
        self.t = 0
        self.episode_terms = {name: np.zeros(num_slots, np.float64) for name in self.reward_cfg.weights}
        self.episode_return = np.zeros(num_slots, np.float64)
        self.episode_start = time.perf_counter()

    def _select_boundary(self) -> None:
        """Keep, per slot, the road-boundary segments it can come within `d_collision` of during the next
        `BOUNDARY_WINDOW_STEPS` steps. The collision term only asks whether one is that near, so the others
        cannot change a reward: the same terms at a fraction of the segments (a group holds thousands)."""
        state, cfg = self.state, self.env_cfg
        speed = np.maximum(state.speed, np.linalg.norm(state.velocity, axis=-1))
        # the fastest the slot can go at each step of the window: per-axis increments bound |Δv| by √2 of one
        gain = np.arange(1, BOUNDARY_WINDOW_STEPS + 1) * np.sqrt(2.0) * cfg.max_speed_increment
        travel = np.minimum(cfg.max_speed, speed[:, None] + gain).sum(axis=-1) * self.dt
        reach = travel + self.reward_cfg.d_collision + _REACH_MARGIN
        squared = rewards.squared_distance_to_segments(state.position, self.boundary_start, self.boundary_end)
        near = self.boundary_valid & (squared <= (reach * reach)[:, None])
        slot, segment = np.nonzero(near)
        count = near.sum(axis=-1)
        column = np.arange(len(slot)) - np.repeat(np.cumsum(count) - count, count)
        width = max(int(count.max(initial=0)), 1)
        self.near_boundary_start = np.zeros((self.num_envs, width, 2), np.float32)
        self.near_boundary_end = np.zeros((self.num_envs, width, 2), np.float32)
        self.near_boundary_valid = np.zeros((self.num_envs, width), bool)
        self.near_boundary_start[slot, column] = self.boundary_start[slot, segment]
        self.near_boundary_end[slot, column] = self.boundary_end[slot, segment]
        self.near_boundary_valid[slot, column] = True

    def _observed_lanes(self, start: np.ndarray) -> np.ndarray:
        """[S, max_lanes] group lanes each slot observes: all of them in order when the group has no more
        lanes than the observation, else the `max_lanes` nearest the slot's start and key positions."""
        pool, record, count = self.pool, self.slot_pool, self.env_cfg.max_lanes
        width = pool.node_position.shape[1]
        if width == count:  # the env checks that the pool holds at least max_lanes lanes
            return np.broadcast_to(np.arange(count), (len(record), count))
        nodes = pool.node_position[record]  # [S, Lg, P, 2]
        nearness = np.full(nodes.shape[:2], np.inf, np.float32)
        for anchor in np.concatenate([start[:, None], self.keys], axis=1).transpose(1, 0, 2):  # [S, 2] each
            gap = np.linalg.norm(nodes - anchor[:, None, None], axis=-1).min(axis=-1)
            nearness = np.minimum(nearness, gap)
        nearness = np.where(pool.lane_valid[record], nearness, np.inf)
        return np.sort(np.argsort(nearness, axis=1, kind="stable")[:, :count], axis=1)

    def _observed_mates(self) -> tuple[np.ndarray, np.ndarray]:
        """[S, max_agents] slots of the mates each slot observes and their validity: every member slot when
        the group fits the observation, else the `max_agents` nearest mates now, in member order."""
        count = self.env_cfg.max_agents
        width = self.mates.shape[1]
        if width <= count:
            pad = count - width
            return np.pad(self.mates, ((0, 0), (0, pad))), np.pad(self.mate_valid, ((0, 0), (0, pad)))
        position = self.state.position
        gap = np.linalg.norm(position[self.mates] - position[:, None], axis=-1)
        gap = np.where(self.mate_valid, gap, np.inf)
        nearest = np.sort(np.argpartition(gap, count - 1, axis=1)[:, :count], axis=1)
        valid = np.take_along_axis(self.mate_valid, nearest, axis=1)
        return np.take_along_axis(self.mates, nearest, axis=1), valid

    # --- observation and reward -----------------------------------------------------------------

    def observe(self) -> dict[str, np.ndarray]:
        """The observation of every slot at the current step."""
        state, cfg = self.state, self.env_cfg
        goal_index = self.goal_of_step[min(self.t, self.horizon - 1)]
        goal = self.keys[:, goal_index]
        ahead = np.minimum(self.t + np.asarray(cfg.lookahead_steps), self.horizon) - 1
        target = self.goal_centre[:, ahead]  # [S, n, 2] what the steps ahead are scored against
        time_left = (self.key_steps[goal_index] - self.t) * self.dt
        horizon_time = self.horizon * self.dt
        lanes = lane_features(
            state,
            self.node_position,
            self.node_direction,
            self.node_offset,
            self.lane_passable[:, :, self.t],
            self.lane_valid,
            cfg,
        )
        neighbors, neighbor_valid = self._observed_mates()
        agents = agent_features(
            state,
            state.position[neighbors],
            state.heading[neighbors],
            state.velocity[neighbors],
            neighbor_valid,
            cfg,
        )
        return {
            "motion": motion_features(state, goal, target, time_left, self.reference, horizon_time, self.dt, cfg),
            "lanes": lanes,
            "lanes_mask": self.lane_valid.astype(np.float32),
            "agents": agents,
            "agents_mask": neighbor_valid.astype(np.float32),
        }

    def _reward_terms(self) -> dict[str, np.ndarray]:
        """Each weighted term's [S] float32 values for the step that just ended (episode step `self.t`)."""
        return {name: rewards.TERMS[name](self).astype(np.float32, copy=False) for name in self.reward_cfg.weights}

    # --- VecEnv API -----------------------------------------------------------------------------

    def reset(self) -> dict[str, np.ndarray]:
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng(self._seeds[0])
        self._reset_seeds()
        self._pack()
        return self.observe()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, 2)

    def vehicle_action(self, actions: np.ndarray) -> np.ndarray:
        """[S, 2] what the vehicle model executes for the policy's `actions` at the current step."""
        actions = np.clip(actions, -1.0, 1.0)
        if self.tracker is None:
            return actions
        base = self.tracker.act(self.state, self.tracked_path, self.t)
        return np.clip(base + self.action_cfg.residual_scale * actions, -1.0, 1.0)

    def advance(self, actions: np.ndarray) -> np.ndarray:
        """One step of every slot, without the VecEnv's observation, infos and auto-reset: the rewards [S].
        Evaluation rollouts call it (and `observe` while steps remain); `step` is it plus that bookkeeping."""
        if self.t % BOUNDARY_WINDOW_STEPS == 0:
            self._select_boundary()
        self.state = vehicle.step(self.state, self.vehicle_action(actions), self.env_cfg, self.dt)
        self.t += 1
        terms = self._reward_terms()
        own = rewards.total_reward(terms, self.reward_cfg)
        reward = rewards.team_reward(own, self.slot_group, self.num_groups, self.reward_cfg)
        self.last_positions, self.last_velocities, self.last_terms = self.state.position, self.state.velocity, terms
        for name, values in terms.items():
            self.episode_terms[name] += values
        self.episode_return += reward
        return reward

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict[str, Any]]]:
        reward = self.advance(self._actions)
        columns = [values.tolist() for values in self.last_terms.values()]
        infos = [dict(zip(self.last_terms, slot_terms, strict=True)) for slot_terms in zip(*columns, strict=True)]
        done = self.t >= self.horizon
        if done:
            self._finish_episode(infos)
        return self.observe(), reward, np.full(self.num_envs, done), infos

    def _finish_episode(self, infos: list[dict[str, Any]]) -> None:
        """Attach the terminal observation and Monitor-style episode stats, then auto-reset every slot."""
        terminal = self.observe()
        elapsed = time.perf_counter() - self.episode_start
        sums = {name: values.tolist() for name, values in self.episode_terms.items()}
        for slot, info in enumerate(infos):
            info["terminal_observation"] = {key: value[slot] for key, value in terminal.items()}
            info["TimeLimit.truncated"] = False
            info["episode"] = {
                "r": float(self.episode_return[slot]),
                "l": self.horizon,
                "t": elapsed,
                **{name: values[slot] for name, values in sums.items()},
            }
        self._pack()

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
