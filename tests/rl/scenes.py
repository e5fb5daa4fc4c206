"""Hand-built scenes for the RL tests: straight lanes with known topology and constant-velocity agents."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import NO_LANE, Agents, AgentType, DrivableArea, Lanes, Scene

HALF_WIDTH = 1.75
NUM_OBSERVED = 20
NUM_FUTURE = 30
DT = 0.1


def make_lanes(
    segments: list[tuple[tuple[float, float], tuple[float, float]]],
    num_steps: int,
    successors: dict[int, int] | None = None,
    left: dict[int, int] | None = None,
    right: dict[int, int] | None = None,
    num_points: int = 11,
) -> Lanes:
    """Straight lanes from `segments` (start, end); links given as {lane: other lane}."""
    start = np.array([s for s, _ in segments], np.float32)
    end = np.array([e for _, e in segments], np.float32)
    fraction = np.linspace(0.0, 1.0, num_points, dtype=np.float32)[None, :, None]
    center = start[:, None] + fraction * (end - start)[:, None]
    direction = (end - start) / np.linalg.norm(end - start, axis=-1, keepdims=True)
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=-1)[:, None]  # left of travel
    count = len(segments)
    predecessors = np.full((count, 1), NO_LANE, np.int32)
    successor_links = np.full((count, 1), NO_LANE, np.int32)
    for lane, successor in (successors or {}).items():
        successor_links[lane, 0] = successor
        predecessors[successor, 0] = lane
    left_neighbor = np.full(count, NO_LANE, np.int32)
    right_neighbor = np.full(count, NO_LANE, np.int32)
    for lane, other in (left or {}).items():
        left_neighbor[lane], right_neighbor[other] = other, lane
    for lane, other in (right or {}).items():
        right_neighbor[lane], left_neighbor[other] = other, lane
    return Lanes(
        centerline=center,
        left_boundary=center + HALF_WIDTH * normal,
        right_boundary=center - HALF_WIDTH * normal,
        turn_direction=np.zeros(count, np.int8),
        is_intersection=np.zeros(count, bool),
        traffic_light=np.zeros((count, num_steps), np.int8),
        predecessors=predecessors,
        successors=successor_links,
        left_neighbor=left_neighbor,
        right_neighbor=right_neighbor,
    )


def make_scene(
    start: np.ndarray,
    velocity: np.ndarray,
    lanes: Lanes | None,
    scene_id: str = "hand",
    valid: np.ndarray | None = None,
) -> Scene:
    """Agents moving at constant `velocity` ([A, 2]) from `start` ([A, 2]) at the current step."""
    num_steps = NUM_OBSERVED + NUM_FUTURE
    offset = (np.arange(num_steps) - (NUM_OBSERVED - 1)) * DT
    start, velocity = np.asarray(start, np.float32), np.asarray(velocity, np.float32)
    count = len(start)
    position = start[:, None] + offset[None, :, None] * velocity[:, None]
    heading = np.repeat(np.arctan2(velocity[:, 1], velocity[:, 0])[:, None], num_steps, axis=1)
    agents = Agents(
        id=np.array([f"a{i}" for i in range(count)]),
        type=np.full(count, AgentType.VEHICLE, np.int8),
        position=position.astype(np.float32),
        heading=heading.astype(np.float32),
        velocity=np.repeat(velocity[:, None], num_steps, axis=1),
        valid=np.ones((count, num_steps), bool) if valid is None else valid,
        focal=np.arange(count) == 0,
        scored=np.ones(count, bool),
    )
    if lanes is None:
        return Scene(scene_id, "synthetic", "none", NUM_OBSERVED, DT, agents, Lanes.empty(num_steps), None)
    polygons = [np.concatenate([lanes.left_boundary[i], lanes.right_boundary[i][::-1]]) for i in range(len(lanes))]
    area = DrivableArea.from_polygons(polygons)
    return Scene(scene_id, "synthetic", "straight", NUM_OBSERVED, DT, agents, lanes, area)


def road_lanes() -> Lanes:
    """0: y=0 eastbound x∈[0,60]; 1: its left neighbour (y=3.5); 2: successor of 0 (x∈[60,120]);
    3: westbound at y=-3.5 (no links); 4: far away eastbound at y=60."""
    segments = [
        ((0, 0), (60, 0)),
        ((0, 3.5), (60, 3.5)),
        ((60, 0), (120, 0)),
        ((120, -3.5), (0, -3.5)),
        ((0, 60), (60, 60)),
    ]
    return make_lanes(segments, NUM_OBSERVED + NUM_FUTURE, successors={0: 2}, left={0: 1})


def road_scene() -> Scene:
    """Agents: 0 on lane 0 heading east (reaches lane 2), 1 on lane 1 beside it, 2 westbound on lane 3,
    3 far away on lane 4, 4 trailing 0 on lane 0."""
    start = [(30, 0), (28, 3.5), (90, -3.5), (10, 60), (5, 0)]
    velocity = [(10, 0), (10, 0), (-10, 0), (10, 0), (10, 0)]
    return make_scene(np.array(start), np.array(velocity), road_lanes())
