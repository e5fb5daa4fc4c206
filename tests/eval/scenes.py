"""Tiny hand-built scenes for the eval tests: a few agents, optionally a few lanes and a drivable area."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import NO_LANE, Agents, AgentType, DrivableArea, Lanes, Scene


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
    centerline = np.stack([np.asarray(c, np.float64) for c in centerlines])  # [L, P, 2]
    tangent = np.gradient(centerline, axis=1)
    tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
    left = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    width = max(1, max(len(s) for s in successors))
    links = np.full((len(centerlines), width), NO_LANE, np.int32)
    for lane, following in enumerate(successors):
        links[lane, : len(following)] = following
    num_lanes = len(centerlines)
    return Lanes(
        centerline=centerline.astype(np.float32),
        left_boundary=(centerline + 1.75 * left).astype(np.float32),
        right_boundary=(centerline - 1.75 * left).astype(np.float32),
        turn_direction=np.zeros(num_lanes, np.int8),
        is_intersection=np.zeros(num_lanes, bool),
        traffic_light=np.zeros((num_lanes, num_steps), np.int8),
        predecessors=np.full((num_lanes, 1), NO_LANE, np.int32),
        successors=links,
        left_neighbor=np.full(num_lanes, NO_LANE, np.int32),
        right_neighbor=np.full(num_lanes, NO_LANE, np.int32),
    )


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
