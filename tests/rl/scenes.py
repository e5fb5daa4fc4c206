"""Hand-built scenes for the RL tests: straight lanes with known topology and constant-velocity agents."""

from __future__ import annotations

import numpy as np

from hybrid.data.scene import Agents, AgentType, DrivableArea, Lanes, Scene
from tests.scenes import lanes_from_centerlines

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
    start = np.array([s for s, _ in segments], np.float64)
    end = np.array([e for _, e in segments], np.float64)
    fraction = np.linspace(0.0, 1.0, num_points)[None, :, None]
    following = [[] for _ in segments]
    for lane, successor in (successors or {}).items():
        following[lane].append(successor)
    centerline = start[:, None] + fraction * (end - start)[:, None]
    return lanes_from_centerlines(centerline, num_steps, HALF_WIDTH, following, left, right)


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


def speed_change_scenes(count: int, seed: int) -> list[Scene]:
    """Single agents on lane 0 whose future speed is 0.7-1.3x the observed one: zero action misses every key."""
    rng = np.random.default_rng(seed)
    lanes = road_lanes()
    scenes = []
    for index in range(count):
        speed, factor = rng.uniform(5.0, 12.0), rng.uniform(0.7, 1.3)
        scene = make_scene(np.array([[rng.uniform(0.0, 20.0), 0.0]]), np.array([[speed, 0.0]]), lanes, f"s{index}")
        elapsed = (np.arange(NUM_OBSERVED + NUM_FUTURE) - (NUM_OBSERVED - 1)) * DT
        future = elapsed > 0
        scene.agents.position[0, future, 0] = (
            scene.agents.position[0, NUM_OBSERVED - 1, 0] + speed * factor * elapsed[future]
        )
        scene.agents.velocity[0, future, 0] = speed * factor
        scenes.append(scene)
    return scenes
