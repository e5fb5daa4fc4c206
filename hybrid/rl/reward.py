"""The paper's scene-compatibility-aware reward (Eq. 5), term by term, over flat arrays of slots.

R_total = w1·R_goal + w2·R_smooth + w3·R_collision, then mixed α·own + (1−α)·sub-scene mean. Each term is
a function registered by name in `TERMS` (`@reward_term`) and weighted by `reward.weights.<name>`; the env,
rollouts, recordings and PPO's logs loop over those names, so adding a term is one function and one weight.
R_smooth as printed in the paper, −N(a; 0, σ), is largest in magnitude for a zero action and so
rewards large actions; `smooth_form=penalty` (the default) uses −(1 − exp(−a²/2σ²)) instead, which
grows with |a| and stays in [−1, 0]. `smooth_form=literal` keeps the printed form.
R_goal as printed centres the heat map on the current key position at every step, which pays an agent
for arriving early and waiting; `goal_form=interpolated` (a deviation, opt-in) centres it on the point
of the start → key path where the agent should be at that step; `goal_form=spline` puts that path on a cubic
spline in time (the start velocity at the start, through every key), which, unlike the linear path, has no
corner at a key and no jump in speed.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from hybrid.core.validation import check_choice

if TYPE_CHECKING:  # the config validates its weights against `TERMS`, and the env calls the terms
    from hybrid.rl.config import RewardConfig
    from hybrid.rl.env import SubSceneVecEnv

# one unweighted [S] value per slot for the step that just ended, read off the env (its state, paths, mates)
RewardTerm = Callable[["SubSceneVecEnv"], np.ndarray]
TERMS: dict[str, RewardTerm] = {}
# keys that the env's infos (SB3's episode and terminal keys, Monitor's r, l, t) and the recordings (the weighted
# total) already use: a term of that name would overwrite them
RESERVED_NAMES = frozenset({"episode", "terminal_observation", "TimeLimit.truncated", "r", "l", "t", "total"})


def reward_term(name: str) -> Callable[[RewardTerm], RewardTerm]:
    """Register the decorated function as the reward term `name`, weighted by `reward.weights.<name>`."""

    def register(term: RewardTerm) -> RewardTerm:
        if name in TERMS or name in RESERVED_NAMES:
            raise ValueError(
                f"reward term name {name!r} is taken (registered: {list(TERMS)}, reserved: {sorted(RESERVED_NAMES)})"
            )
        TERMS[name] = term
        return term

    return register


def check_weights(cfg: RewardConfig) -> None:
    """Every name in `reward.weights` is a registered term: checked when the config is built
    (`hybrid.config.to_config`) and by the env, here beside the registry."""
    for name in cfg.weights:
        check_choice("reward.weights", name, TERMS)


def goal_path(start: np.ndarray, keys: np.ndarray, key_steps: np.ndarray) -> np.ndarray:
    """[S, H, 2] where each agent should be after episode steps 1..H: linear in time from the start
    position through its key positions (`goal_form=interpolated`, the time-aware heat-map centre)."""
    waypoint_steps = np.concatenate([[0], key_steps])
    waypoints = np.concatenate([start[:, None], keys], axis=1)  # [S, n_key + 1, 2]
    step = np.arange(1, int(key_steps.max()) + 1)
    after = np.searchsorted(waypoint_steps, step)  # first waypoint at or after each step
    fraction = (step - waypoint_steps[after - 1]) / (waypoint_steps[after] - waypoint_steps[after - 1])
    fraction = fraction[None, :, None]
    return ((1 - fraction) * waypoints[:, after - 1] + fraction * waypoints[:, after]).astype(np.float32)


def goal_spline(start: np.ndarray, start_velocity: np.ndarray, keys: np.ndarray, key_steps: np.ndarray) -> np.ndarray:
    """[S, H, 2] the time-aware path of `goal_form=spline`: a cubic spline in time (in steps) from the start
    position, leaving it at `start_velocity` (per step: m/s × dt is the caller's), through every key position,
    with zero acceleration at the last key; it passes exactly through each key at its step."""
    count, num_keys = keys.shape[:2]
    if count == 0:
        return np.zeros((0, int(key_steps.max()), 2), np.float32)
    knots = np.concatenate([[0], key_steps]).astype(np.float64)
    values = np.concatenate([start[:, None], keys], axis=1).transpose(1, 0, 2).reshape(num_keys + 1, -1)
    slope = start_velocity.reshape(-1).astype(np.float64)
    spline = CubicSpline(knots, values, axis=0, bc_type=((1, slope), (2, np.zeros_like(slope))))
    path = spline(np.arange(1, int(key_steps.max()) + 1, dtype=np.float64))  # [H, S * 2]
    return path.reshape(-1, count, 2).transpose(1, 0, 2).astype(np.float32)


def goal_reward(
    position: np.ndarray, goal: np.ndarray, at_key_step: np.ndarray | bool, cfg: RewardConfig
) -> np.ndarray:
    """Heat of the current position in a Gaussian map around the goal (peak 1), boosted at the key step."""
    squared = np.sum((position - goal) ** 2, axis=-1)
    heat = np.exp(-squared / (2 * cfg.goal_sigma**2))
    return np.where(at_key_step, cfg.key_step_bonus * heat, heat).astype(np.float32)


def _gaussian(value: np.ndarray, sigma: float) -> np.ndarray:
    return np.exp(-(value**2) / (2 * sigma**2))


def smooth_reward(accel: np.ndarray, angle_increment: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """Mean of the acceleration and front-wheel-angle-increment terms, each in [−1, 0]."""
    accel_heat = _gaussian(accel, cfg.smooth_sigma_accel)
    steer_heat = _gaussian(angle_increment, cfg.smooth_sigma_steer)
    if cfg.smooth_form == "literal":
        return (-0.5 * (accel_heat + steer_heat)).astype(np.float32)
    return (-0.5 * ((1 - accel_heat) + (1 - steer_heat))).astype(np.float32)


def min_distance_to_points(points: np.ndarray, others: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Distance from each of `S` points to the nearest valid one of its `A` others ([S, A, 2]); inf if none."""
    dx, dy = others[..., 0] - points[:, None, 0], others[..., 1] - points[:, None, 1]
    return np.sqrt(np.where(valid, dx * dx + dy * dy, np.inf).min(axis=-1, initial=np.inf))


def squared_distance_to_segments(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """[S, B] squared distance from each of `S` points to each of its `B` segments ([S, B, 2])."""
    ex, ey = end[..., 0] - start[..., 0], end[..., 1] - start[..., 1]
    dx, dy = points[:, None, 0] - start[..., 0], points[:, None, 1] - start[..., 1]
    fraction = np.clip((dx * ex + dy * ey) / np.maximum(ex * ex + ey * ey, 1e-12), 0.0, 1.0)
    nx, ny = dx - fraction * ex, dy - fraction * ey
    return nx * nx + ny * ny


def min_distance_to_segments(points: np.ndarray, start: np.ndarray, end: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Distance from each of `S` points to the nearest valid one of its `B` segments ([S, B, 2]); inf if none."""
    squared = squared_distance_to_segments(points, start, end)
    return np.sqrt(np.where(valid, squared, np.inf).min(axis=-1, initial=np.inf))


def collision_reward(min_distance: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    return np.where(min_distance < cfg.d_collision, -1.0, 0.0).astype(np.float32)


def total_reward(terms: dict[str, np.ndarray], cfg: RewardConfig) -> np.ndarray:
    """Σ weight·term, added left to right in the order of `reward.weights` (the float order is part of the result)."""
    weighted = (weight * terms[name] for name, weight in cfg.weights.items())
    return functools.reduce(operator.add, weighted).astype(np.float32)


def team_reward(own: np.ndarray, group: np.ndarray, num_groups: int, cfg: RewardConfig) -> np.ndarray:
    """α·own + (1−α)·mean of `own` over the slot's group (`group[s]` in [0, num_groups))."""
    count = np.bincount(group, minlength=num_groups)
    mean = np.bincount(group, weights=own, minlength=num_groups) / np.maximum(count, 1)
    return (cfg.alpha * own + (1 - cfg.alpha) * mean[group]).astype(np.float32)


@reward_term("goal")
def goal_term(env: SubSceneVecEnv) -> np.ndarray:
    """Heat around this step's centre of the `goal_form` path, boosted at a key step."""
    step = env.t - 1
    return goal_reward(env.state.position, env.goal_centre[:, step], env.is_key_step[step], env.reward_cfg)


@reward_term("smooth")
def smooth_term(env: SubSceneVecEnv) -> np.ndarray:
    return smooth_reward(env.state.accel, env.state.angle_increment, env.reward_cfg)


@reward_term("collision")
def collision_term(env: SubSceneVecEnv) -> np.ndarray:
    """−1 within `d_collision` of a group mate or of a road boundary near the slot (`_select_boundary`)."""
    position = env.state.position
    to_agents = min_distance_to_points(position, position[env.mates], env.mate_valid)
    to_road = min_distance_to_segments(
        position, env.near_boundary_start, env.near_boundary_end, env.near_boundary_valid
    )
    return collision_reward(np.minimum(to_agents, to_road), env.reward_cfg)
