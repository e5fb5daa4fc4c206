"""Tiny hand-built scenes for the eval tests: a few agents, optionally a few lanes and a drivable area."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import Agents, AgentType, DrivableArea, Lanes, Scene
from tests.scenes import lanes_from_centerlines


def make_agents(positions: np.ndarray, dt: float, valid: np.ndarray | None = None, focal=None) -> Agents:
    """Agents from positions `[A, T, 2]`; velocity by central differences, heading along it."""
    positions = np.asarray(positions, np.float64)
    num_agents, num_steps = positions.shape[:2]
    velocity = np.gradient(positions, dt, axis=1) if num_steps > 1 else np.zeros_like(positions)
    valid = np.ones((num_agents, num_steps), bool) if valid is None else np.asarray(valid, bool)
    focal = np.zeros(num_agents, bool) if focal is None else np.asarray(focal, bool)
    return Agents(
        id=np.array([f"agent{i}" for i in range(num_agents)]),
        type=np.full(num_agents, AgentType.VEHICLE, np.int8),
        position=np.where(valid[..., None], positions, 0.0).astype(np.float32),
        heading=np.arctan2(velocity[..., 1], velocity[..., 0]).astype(np.float32),
        velocity=np.where(valid[..., None], velocity, 0.0).astype(np.float32),
        valid=valid,
        focal=focal,
        scored=np.ones(num_agents, bool),
    )


def make_lanes(centerlines: list[np.ndarray], successors: list[list[int]], num_steps: int) -> Lanes:
    """Lanes from centerlines of equal point count, with boundaries 1.75 m to either side."""
    centerline = np.stack([np.asarray(c, np.float64) for c in centerlines])
    return lanes_from_centerlines(centerline, num_steps, 1.75, successors)


def square_area(low: float, high: float) -> DrivableArea:
    corners = np.array([[low, low], [high, low], [high, high], [low, high]], np.float32)
    return DrivableArea.from_polygons([corners])


def make_scene(
    positions: np.ndarray,
    num_observed: int,
    dt: float = 0.1,
    valid: np.ndarray | None = None,
    focal=None,
    lanes: Lanes | None = None,
    drivable_area: DrivableArea | None = None,
    scene_id: str = "scene",
) -> Scene:
    agents = make_agents(positions, dt, valid, focal)
    num_steps = agents.valid.shape[1]
    return Scene(
        scene_id=scene_id,
        source="synthetic",
        city="test",
        num_observed=num_observed,
        dt=dt,
        agents=agents,
        lanes=Lanes.empty(num_steps) if lanes is None else lanes,
        drivable_area=drivable_area,
    )


def straight_tracks(start: np.ndarray, velocity: np.ndarray, num_steps: int, dt: float = 0.1) -> np.ndarray:
    """Constant-velocity tracks `[A, T, 2]` from starts `[A, 2]` and velocities `[A, 2]`."""
    time = np.arange(num_steps) * dt
    return np.asarray(start)[:, None, :] + time[None, :, None] * np.asarray(velocity)[:, None, :]
