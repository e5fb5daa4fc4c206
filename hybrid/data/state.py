"""The current state of an agent, estimated once from its observed track and shared by everyone who needs it.

Every predictor that starts from the current state (the baselines, the spline, the RL env's vehicles, the
tracker) and the kinematic-feasibility metric that judges the handover from the observation to the
prediction read this one estimate, so the metric never fails a prediction for starting where the predictor
was told to start. Observed positions carry noise (synthetic: `data.synthetic.position_noise`, AV1: the
tracker's), which a last-step difference turns into m/s of velocity noise; the velocity is therefore the
least-squares slope over the last `VELOCITY_WINDOW` observed positions, a line fit that averages the noise
out. That slope is the mean velocity over the window, so it refers to the window's mean time (`time`,
about 0.2 s before the current step), which the feasibility metric uses as the time of the start velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.core.prediction import rows_by_scene
from hybrid.data.scene import Scene

VELOCITY_WINDOW = 5  # observed steps the current velocity is fitted over
MIN_DIRECTION_SPEED = 0.5  # m/s, below this the direction of a fitted velocity is noise: use the tracked heading


@dataclass(frozen=True)
class StartState:
    """The estimated current state of N agents of one scene."""

    position: np.ndarray  # [N, 2] at the current step
    velocity: np.ndarray  # [N, 2] fitted over the last observed positions (the scene's own where it cannot be)
    heading: np.ndarray  # [N] the direction of `velocity` when moving, else the tracked heading
    time: np.ndarray  # [N] s, relative to the current step, that `velocity` refers to (<= 0)


def estimate_velocity(positions: np.ndarray, valid: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares slope of position over time, per agent, from `[N, W, 2]` and `[N, W]`.

    Returns `(velocity [N, 2], fitted [N] bool)`; agents with fewer than two valid positions in the
    window are not fitted (velocity zero).
    """
    velocity, fitted, _ = _fit(positions, valid, dt)
    return velocity, fitted


def _fit(positions: np.ndarray, valid: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    weight = valid.astype(np.float64)
    count = weight.sum(axis=1)
    time = np.arange(positions.shape[1]) * dt
    safe_count = np.maximum(count, 1.0)
    mean_time = (weight * time).sum(axis=1) / safe_count
    mean_position = (weight[..., None] * positions).sum(axis=1) / safe_count[:, None]
    centred_time = (time - mean_time[:, None]) * weight
    variance = (centred_time * (time - mean_time[:, None])).sum(axis=1)
    covariance = (centred_time[..., None] * (positions - mean_position[:, None])).sum(axis=1)
    fitted = (count >= 2) & (variance > 0)
    velocity = np.where(fitted[:, None], covariance / np.where(fitted, variance, 1.0)[:, None], 0.0)
    return velocity, fitted, mean_time


def start_states(scene: Scene, agents: np.ndarray, window: int = VELOCITY_WINDOW) -> StartState:
    """The current state of `agents` of `scene` (all observed at the current step)."""
    now = scene.current_step
    if not scene.agents.valid[agents, now].all():
        raise ValueError(f"scene {scene.scene_id}: an agent to predict is unobserved at the current step")
    first = max(now + 1 - window, 0)
    fitted_velocity, fitted, mean_time = _fit(
        scene.agents.position[agents, first : now + 1].astype(np.float64),
        scene.agents.valid[agents, first : now + 1],
        scene.dt,
    )
    velocity = np.where(fitted[:, None], fitted_velocity, scene.agents.velocity[agents, now])
    time = np.where(fitted, mean_time - (now - first) * scene.dt, 0.0)
    tracked = scene.agents.heading[agents, now].astype(np.float64)
    moving = np.linalg.norm(velocity, axis=-1) >= MIN_DIRECTION_SPEED
    heading = np.where(moving, np.arctan2(velocity[:, 1], velocity[:, 0]), tracked)
    return StartState(scene.agents.position[agents, now].astype(np.float64), velocity, heading, time)


@dataclass(frozen=True)
class AgentStates:
    """The current state of N agents drawn from a list of scenes, one row per agent."""

    scene_index: np.ndarray  # [N] int64
    agent_index: np.ndarray  # [N] int64
    position: np.ndarray  # [N, 2], at the current step
    velocity: np.ndarray  # [N, 2], least-squares fit over the last observed positions
    direction: np.ndarray  # [N, 2] unit vector of motion
    num_future: int
    dt: float
    velocity_time: np.ndarray  # [N] s before the current step (<= 0) that `velocity` refers to

    @property
    def speed(self) -> np.ndarray:
        return np.linalg.norm(self.velocity, axis=-1)


def agent_states(
    scenes: list[Scene], scene_index: np.ndarray, agent_index: np.ndarray, velocity_window: int = VELOCITY_WINDOW
) -> AgentStates:
    """Current position, robust velocity and direction of motion of the given agents (rows of a prediction):
    the shared estimate of `start_states`, which the RL env starts its vehicles from too."""
    num_future, dt = _common_horizon(scenes)
    rows = len(scene_index)
    position, velocity, direction = np.zeros((rows, 2)), np.zeros((rows, 2)), np.zeros((rows, 2))
    velocity_time = np.zeros(rows)
    for s, scene_rows in enumerate(rows_by_scene(scene_index, len(scenes))):
        state = start_states(scenes[s], agent_index[scene_rows], velocity_window)
        position[scene_rows] = state.position
        velocity[scene_rows] = state.velocity
        direction[scene_rows] = np.stack([np.cos(state.heading), np.sin(state.heading)], axis=-1)
        velocity_time[scene_rows] = state.time
    return AgentStates(scene_index, agent_index, position, velocity, direction, num_future, dt, velocity_time)


def _common_horizon(scenes: list[Scene]) -> tuple[int, float]:
    """The one (num_future, dt) of a list of scenes: a Prediction has a single horizon."""
    if not scenes:
        raise ValueError("a predictor needs at least one scene")
    first = scenes[0]
    for scene in scenes:
        if (scene.num_future, scene.dt) != (first.num_future, first.dt):
            raise ValueError(
                f"scene {scene.scene_id}: (num_future, dt) = {(scene.num_future, scene.dt)} differs from "
                f"{(first.num_future, first.dt)} of scene {first.scene_id}"
            )
    return first.num_future, first.dt
