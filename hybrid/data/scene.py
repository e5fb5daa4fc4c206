"""The one scene model every source produces: numpy arrays in the world frame.

A scene covers `num_steps = num_observed + num_future` steps at `dt` seconds. Arrays are
dense and padded so that every consumer can vectorise over agents, lanes and steps.
Map-free sources (Argoverse 1 CSVs) carry an empty `Lanes` and `drivable_area=None`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class AgentType(IntEnum):
    VEHICLE = 0
    PEDESTRIAN = 1
    CYCLIST = 2
    MOTORCYCLIST = 3
    BUS = 4
    STATIC = 5
    UNKNOWN = 6


class TrafficLight(IntEnum):
    """Per-step state of the signal that controls a lane (NONE: the lane is unsignalised)."""

    NONE = 0
    GREEN = 1
    YELLOW = 2
    RED = 3


class TurnDirection(IntEnum):
    """Direction of travel through a lane, relative to its entry heading."""

    STRAIGHT = 0
    LEFT = 1
    RIGHT = 2


NO_LANE = -1  # padding value in every lane-index array
# m: Scene positions are float32, whose spacing stays under 1 cm below 1e5 m (0.5 m at 1e7): the loaders reject
# coordinates beyond it rather than keep silently rounded geometry (AV1 and AV2 city frames span a few km)
MAX_COORDINATE = 1e5


@dataclass(frozen=True)
class Agents:
    """Tracks of `A` agents over `T` steps. Invalid steps hold zeros and `valid=False`."""

    id: np.ndarray  # [A] str
    type: np.ndarray  # [A] int8, AgentType
    position: np.ndarray  # [A, T, 2] float32, metres
    heading: np.ndarray  # [A, T] float32, radians
    velocity: np.ndarray  # [A, T, 2] float32, m/s
    valid: np.ndarray  # [A, T] bool
    focal: np.ndarray  # [A] bool, the agents the benchmark scores (AV1 AGENT, AV2 focal)
    scored: np.ndarray  # [A] bool, agents whose futures count for scene-level metrics

    def __len__(self) -> int:
        return int(self.id.shape[0])

    def subset(self, index: np.ndarray) -> Agents:
        return Agents(**{name: getattr(self, name)[index] for name in _AGENT_FIELDS})


_AGENT_FIELDS = ("id", "type", "position", "heading", "velocity", "valid", "focal", "scored")


@dataclass(frozen=True)
class Lanes:
    """`L` lanes, each resampled to `P` points ordered along the direction of travel."""

    centerline: np.ndarray  # [L, P, 2] float32
    left_boundary: np.ndarray  # [L, P, 2] float32
    right_boundary: np.ndarray  # [L, P, 2] float32
    turn_direction: np.ndarray  # [L] int8, TurnDirection
    is_intersection: np.ndarray  # [L] bool
    traffic_light: np.ndarray  # [L, T] int8, TrafficLight per step
    predecessors: np.ndarray  # [L, Np] int32, NO_LANE padded
    successors: np.ndarray  # [L, Ns] int32, NO_LANE padded
    left_neighbor: np.ndarray  # [L] int32, NO_LANE when absent
    right_neighbor: np.ndarray  # [L] int32, NO_LANE when absent

    def __len__(self) -> int:
        return int(self.centerline.shape[0])

    @staticmethod
    def empty(num_steps: int, num_points: int = 2) -> Lanes:
        """The map-free case: no lanes at all."""
        points = np.zeros((0, num_points, 2), np.float32)
        no_links = np.zeros((0, 1), np.int32)
        return Lanes(
            centerline=points,
            left_boundary=points,
            right_boundary=points,
            turn_direction=np.zeros(0, np.int8),
            is_intersection=np.zeros(0, bool),
            traffic_light=np.zeros((0, num_steps), np.int8),
            predecessors=no_links,
            successors=no_links,
            left_neighbor=np.zeros(0, np.int32),
            right_neighbor=np.zeros(0, np.int32),
        )


@dataclass(frozen=True)
class DrivableArea:
    """Polygons whose union is the drivable area, padded to `V` vertices."""

    vertices: np.ndarray  # [G, V, 2] float32, world frame
    num_vertices: np.ndarray  # [G] int32, the real vertex count of each polygon

    def __len__(self) -> int:
        return int(self.vertices.shape[0])

    @staticmethod
    def from_polygons(polygons: list[np.ndarray]) -> DrivableArea:
        longest = max((len(p) for p in polygons), default=3)
        vertices = np.zeros((len(polygons), longest, 2), np.float32)
        for i, polygon in enumerate(polygons):
            vertices[i, : len(polygon)] = polygon
            vertices[i, len(polygon) :] = polygon[-1]  # repeated last vertex: a zero-length edge
        counts = np.array([len(p) for p in polygons], np.int32)
        return DrivableArea(vertices=vertices, num_vertices=counts)


@dataclass(frozen=True)
class Scene:
    """One scenario: agents, lanes and drivable area in the world frame."""

    scene_id: str
    source: str  # "synthetic" | "av1" | "av2"
    city: str  # map family for synthetic data, city name for Argoverse
    num_observed: int
    dt: float
    agents: Agents
    lanes: Lanes
    drivable_area: DrivableArea | None
    metadata: dict = field(default_factory=dict)  # source-specific extras (e.g. interaction flags)

    @property
    def num_steps(self) -> int:
        return int(self.agents.valid.shape[1])

    @property
    def num_future(self) -> int:
        return self.num_steps - self.num_observed

    @property
    def has_map(self) -> bool:
        return len(self.lanes) > 0 and self.drivable_area is not None

    @property
    def current_step(self) -> int:
        """Index of the last observed step: the agent-centric frames are anchored here."""
        return self.num_observed - 1


def prediction_targets(scene: Scene) -> np.ndarray:
    """Indices of the agents every predictor must predict: those observed at the current step."""
    return np.flatnonzero(scene.agents.valid[:, scene.current_step])
