"""Vehicle models the policy drives: a kinematic single-track (bicycle) model or a holonomic point mass.

Both act on flat arrays over all slots at once. The action is 2-D in [-1, 1] (SB3's Gaussian policy,
clipped): bicycle = (steering-angle increment, speed increment), point mass = velocity increment in
the agent frame (longitudinal, lateral); both are scaled by the env's max increments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.core.geometry import to_world, wrap_angle
from hybrid.rl.config import EnvConfig


@dataclass
class VehicleState:
    """State of `S` vehicles, plus what the last step did (for the observation and the smoothness reward)."""

    position: np.ndarray  # [S, 2] world frame
    heading: np.ndarray  # [S]
    speed: np.ndarray  # [S] >= 0
    steer: np.ndarray  # [S] front-wheel angle (0 for the point mass)
    velocity: np.ndarray  # [S, 2] world frame
    accel: np.ndarray  # [S] longitudinal acceleration of the last step
    angle_increment: np.ndarray  # [S] front-wheel angle increment (point mass: heading change) of the last step
    yaw_rate: np.ndarray  # [S]


def initial_state(
    position: np.ndarray, heading: np.ndarray, velocity: np.ndarray, yaw_rate: np.ndarray, cfg: EnvConfig
) -> VehicleState:
    """Start from observed states; the bicycle's steering angle is the one that explains the yaw rate."""
    speed = np.minimum(np.linalg.norm(velocity, axis=-1), cfg.max_speed).astype(np.float32)
    if cfg.kinematics:
        steer = np.arctan(cfg.wheelbase * yaw_rate / np.maximum(speed, 1.0))
        steer = np.clip(steer, -cfg.max_steer, cfg.max_steer).astype(np.float32)
        direction = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        velocity = speed[:, None] * direction
    else:
        steer = np.zeros_like(speed)
    zeros = np.zeros_like(speed)
    return VehicleState(
        position=position.astype(np.float32),
        heading=heading.astype(np.float32),
        speed=speed,
        steer=steer,
        velocity=velocity.astype(np.float32),
        accel=zeros,
        angle_increment=zeros.copy(),
        yaw_rate=yaw_rate.astype(np.float32),
    )


def step(state: VehicleState, action: np.ndarray, cfg: EnvConfig, dt: float) -> VehicleState:
    action = np.clip(action, -1.0, 1.0)
    return bicycle_step(state, action, cfg, dt) if cfg.kinematics else point_mass_step(state, action, cfg, dt)


def bicycle_step(state: VehicleState, action: np.ndarray, cfg: EnvConfig, dt: float) -> VehicleState:
    """Rear-axle single-track model, integrated exactly over the step (an arc of radius L / tan δ)."""
    steer = np.clip(state.steer + action[:, 0] * cfg.max_steer_increment, -cfg.max_steer, cfg.max_steer)
    speed = np.clip(state.speed + action[:, 1] * cfg.max_speed_increment, 0.0, cfg.max_speed)
    yaw_rate = speed * np.tan(steer) / cfg.wheelbase
    turn = yaw_rate * dt
    heading = state.heading + turn
    curved = np.abs(turn) > 1e-6
    safe_rate = np.where(curved, yaw_rate, 1.0)
    sin0, cos0, sin1, cos1 = np.sin(state.heading), np.cos(state.heading), np.sin(heading), np.cos(heading)
    dx = np.where(curved, speed / safe_rate * (sin1 - sin0), speed * dt * cos0)
    dy = np.where(curved, speed / safe_rate * (cos0 - cos1), speed * dt * sin0)
    position = state.position + np.stack([dx, dy], axis=-1)
    velocity = speed[:, None] * np.stack([cos1, sin1], axis=-1)
    return VehicleState(
        position=position.astype(np.float32),
        heading=wrap_angle(heading).astype(np.float32),
        speed=speed.astype(np.float32),
        steer=steer.astype(np.float32),
        velocity=velocity.astype(np.float32),
        accel=((speed - state.speed) / dt).astype(np.float32),
        angle_increment=(steer - state.steer).astype(np.float32),
        yaw_rate=yaw_rate.astype(np.float32),
    )


def point_mass_step(state: VehicleState, action: np.ndarray, cfg: EnvConfig, dt: float) -> VehicleState:
    """Holonomic point mass: the action is a velocity increment in the agent frame, |Δv| bounded per axis."""
    cos, sin = np.cos(state.heading), np.sin(state.heading)
    increment = action * cfg.max_speed_increment
    velocity = state.velocity + to_world(increment, cos, sin)
    speed = np.linalg.norm(velocity, axis=-1)
    too_fast = speed > cfg.max_speed
    velocity = np.where(too_fast[:, None], velocity * (cfg.max_speed / np.maximum(speed, 1e-6))[:, None], velocity)
    speed = np.minimum(speed, cfg.max_speed)
    moving = speed > 0.5  # below walking pace the direction of the velocity is noise: keep the heading
    heading = np.where(moving, np.arctan2(velocity[:, 1], velocity[:, 0]), state.heading)
    turn = wrap_angle(heading - state.heading)
    return VehicleState(
        position=(state.position + velocity * dt).astype(np.float32),
        heading=heading.astype(np.float32),
        speed=speed.astype(np.float32),
        steer=np.zeros_like(state.steer),
        velocity=velocity.astype(np.float32),
        accel=((speed - state.speed) / dt).astype(np.float32),
        angle_increment=turn.astype(np.float32),
        yaw_rate=(turn / dt).astype(np.float32),
    )
