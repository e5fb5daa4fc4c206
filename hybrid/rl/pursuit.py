"""The base controller of the residual action (`policy.action=residual`): pure pursuit along the time-aware path.

The env's goal centre `path` [S, H, 2] says where each agent should be after steps 1..H. For the bicycle the
steering aims at the path point `lookahead` steps ahead (rear-axle pure pursuit: curvature 2·y / d² of that
point in the agent's frame, front-wheel angle atan(L·κ)), and the speed is the one that closes the along-track
gap to the point `speed_steps` ahead in that many steps. For the point mass the velocity is the one that reaches
the point `speed_steps` ahead. Both are returned as env actions in [-1, 1] (increments over the env's bounds), so
the vehicle model's own limits hold whatever the policy adds.
"""

from __future__ import annotations

import numpy as np

from hybrid.rl.config import EnvConfig
from hybrid.rl.vehicle import VehicleState

_MIN_AIM = 0.5  # m: an aim point closer than this (a parked agent) keeps the steering as it is


def _path_point(path: np.ndarray, t: int, ahead: int) -> np.ndarray:
    """[S, 2] the path position `ahead` steps after episode step `t` (the last one past the horizon)."""
    return path[:, min(t + ahead, path.shape[1]) - 1]


def pursuit_action(
    state: VehicleState, path: np.ndarray, t: int, lookahead: int, speed_steps: int, cfg: EnvConfig, dt: float
) -> np.ndarray:
    """[S, 2] the controller's action at episode step `t` (0 = before the first step)."""
    cos, sin = np.cos(state.heading), np.sin(state.heading)
    target = _path_point(path, t, speed_steps) - state.position
    if not cfg.kinematics:
        velocity = target / (speed_steps * dt) - state.velocity
        local = np.stack([cos * velocity[:, 0] + sin * velocity[:, 1], cos * velocity[:, 1] - sin * velocity[:, 0]], -1)
        return np.clip(local / cfg.max_speed_increment, -1.0, 1.0).astype(np.float32)
    aim = _path_point(path, t, lookahead) - state.position
    forward = cos * aim[:, 0] + sin * aim[:, 1]
    left = cos * aim[:, 1] - sin * aim[:, 0]
    distance_sq = forward**2 + left**2
    curvature = 2.0 * left / np.maximum(distance_sq, _MIN_AIM**2)
    steer = np.where(distance_sq < _MIN_AIM**2, state.steer, np.arctan(cfg.wheelbase * curvature))
    steer = np.clip(steer, -cfg.max_steer, cfg.max_steer)
    gap = cos * target[:, 0] + sin * target[:, 1]
    speed = np.clip(gap / (speed_steps * dt), 0.0, cfg.max_speed)
    action = np.stack(
        [(steer - state.steer) / cfg.max_steer_increment, (speed - state.speed) / cfg.max_speed_increment], -1
    )
    return np.clip(action, -1.0, 1.0).astype(np.float32)
