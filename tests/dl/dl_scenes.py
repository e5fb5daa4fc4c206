"""Small random-but-plausible scenes for the DL tests: two-way straight roads and agents on them."""

from __future__ import annotations

import dataclasses

import numpy as np

from hybrid.data.scene import Agents, AgentType, DrivableArea, Lanes, Scene
from tests.scenes import lanes_from_centerlines

LANE_WIDTH = 3.5


def make_lanes(
    rng: np.random.Generator, num_roads: int, num_steps: int, num_points: int = 11
) -> tuple[Lanes, DrivableArea]:
    """`num_roads` straight 60 m roads, each two lanes of opposite direction, and their pavement."""
    centre = rng.uniform(-40, 40, (num_roads, 2))
    angle = rng.uniform(-np.pi, np.pi, num_roads)
    along = np.stack([np.cos(angle), np.sin(angle)], -1)
    left = np.stack([-along[:, 1], along[:, 0]], -1)
    t = np.linspace(-30, 30, num_points)
    forward = centre[:, None] + t[None, :, None] * along[:, None] - 0.5 * LANE_WIDTH * left[:, None]
    backward = centre[:, None] - t[None, :, None] * along[:, None] + 0.5 * LANE_WIDTH * left[:, None]
    centerline = np.concatenate([forward, backward])  # [2R, P, 2]
    num_lanes = 2 * num_roads
    lanes = lanes_from_centerlines(
        centerline,
        num_steps,
        0.5 * LANE_WIDTH,
        turn_direction=rng.integers(0, 3, num_lanes).astype(np.int8),
        is_intersection=rng.random(num_lanes) < 0.3,
        traffic_light=rng.integers(0, 4, (num_lanes, num_steps)).astype(np.int8),
    )
    half_length, half_width = 31.0, LANE_WIDTH + 0.25
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64) * [half_length, half_width]
    polygons = [
        (centre[r] + corners[:, :1] * along[r] + corners[:, 1:] * left[r]).astype(np.float32) for r in range(num_roads)
    ]
    return lanes, DrivableArea.from_polygons(polygons)


def make_scene(
    seed: int,
    num_agents: int = 8,
    num_roads: int = 3,
    with_map: bool = True,
    num_points: int = 11,
    num_observed: int = 20,
    num_future: int = 30,
    dt: float = 0.1,
) -> Scene:
    """Agents drive along random lanes at constant speed; some tracks start late or end early."""
    rng = np.random.default_rng(seed)
    num_steps = num_observed + num_future
    lanes, area = make_lanes(rng, num_roads, num_steps, num_points)
    lane = rng.integers(0, len(lanes), num_agents)
    start, end = lanes.centerline[lane, 0].astype(np.float64), lanes.centerline[lane, -1].astype(np.float64)
    direction = (end - start) / np.linalg.norm(end - start, axis=-1, keepdims=True)
    speed = rng.uniform(0.0, 12.0, num_agents)
    offset = rng.uniform(0.0, 20.0, num_agents)
    time = np.arange(num_steps) * dt
    travelled = offset[:, None] + speed[:, None] * time[None]
    position = start[:, None] + travelled[..., None] * direction[:, None]
    position += rng.normal(0.0, 0.05, position.shape)
    heading = np.repeat(np.arctan2(direction[:, 1], direction[:, 0])[:, None], num_steps, axis=1)
    velocity = np.repeat((speed[:, None] * direction)[:, None], num_steps, axis=1)
    valid = np.ones((num_agents, num_steps), bool)
    late = rng.random(num_agents) < 0.2
    valid[late, : rng.integers(1, num_observed - 1)] = False
    early = rng.random(num_agents) < 0.2
    valid[early, rng.integers(num_observed + 1, num_steps) :] = False
    valid[0] = True  # the focal agent is observed throughout
    if num_agents > 2:
        valid[-1, num_observed - 1 :] = False  # one track vanishes before the current step
    agents = Agents(
        id=np.array([f"agent_{i}" for i in range(num_agents)]),
        type=np.where(rng.random(num_agents) < 0.8, AgentType.VEHICLE, AgentType.CYCLIST).astype(np.int8),
        position=np.where(valid[..., None], position, 0.0).astype(np.float32),
        heading=np.where(valid, heading, 0.0).astype(np.float32),
        velocity=np.where(valid[..., None], velocity, 0.0).astype(np.float32),
        valid=valid,
        focal=np.arange(num_agents) == 0,
        scored=np.arange(num_agents) < 3,
    )
    if not with_map:
        lanes, area = Lanes.empty(num_steps), None
    return Scene(
        scene_id=f"test_{seed}_{'map' if with_map else 'nomap'}",
        source="synthetic",
        city="test",
        num_observed=num_observed,
        dt=dt,
        agents=agents,
        lanes=lanes,
        drivable_area=area,
    )


def transform_scene(scene: Scene, angle: float, translation: tuple[float, float]) -> Scene:
    """The same scene rotated by `angle` and shifted by `translation` in world coordinates."""
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    shift = np.asarray(translation)

    def move(points: np.ndarray) -> np.ndarray:
        return (points.astype(np.float64) @ rotation.T + shift).astype(np.float32)

    agents = scene.agents
    valid = agents.valid[..., None]
    moved_agents = dataclasses.replace(
        agents,
        position=np.where(valid, move(agents.position), 0.0).astype(np.float32),
        heading=np.where(agents.valid, agents.heading + angle, 0.0).astype(np.float32),
        velocity=np.where(valid, agents.velocity.astype(np.float64) @ rotation.T, 0.0).astype(np.float32),
    )
    lanes = dataclasses.replace(
        scene.lanes,
        centerline=move(scene.lanes.centerline),
        left_boundary=move(scene.lanes.left_boundary),
        right_boundary=move(scene.lanes.right_boundary),
    )
    area = scene.drivable_area
    if area is not None:
        area = DrivableArea(vertices=move(area.vertices), num_vertices=area.num_vertices)
    return dataclasses.replace(scene, agents=moved_agents, lanes=lanes, drivable_area=area)
