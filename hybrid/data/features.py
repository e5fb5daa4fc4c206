"""Scene → agent-centric arrays (HiVT style) → padded torch `Batch`.

Every agent observed at the current step (`prediction_targets`) becomes a node and the centre of
its own frame: translated to its current position and rotated to its current heading. Everything
the model sees is expressed in such a frame, so its outputs do not depend on where the scene sits
in the world. The local graph of every centre keeps its `max_agent_neighbors` nearest agents and
`max_lane_neighbors` nearest lane segments within `local_radius`, so its cost is linear in the scene
size. Geometry is computed in float64 and stored in float32.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import torch

from hybrid.core.geometry import to_frame
from hybrid.data.scene import AgentType, Scene, TrafficLight, TurnDirection, prediction_targets

EDGE_FEATURES = 4  # relative x, y in the centre frame, cos and sin of the relative heading
LANE_ATTRIBUTES = 1 + len(TurnDirection) + len(TrafficLight)  # intersection, turn one-hot, light one-hot
LANE_NODE_FEATURES = 2 + 2 + LANE_ATTRIBUTES  # segment vector, relative position, attributes
NUM_AGENT_TYPES = len(AgentType)


@dataclass(frozen=True)
class SceneFeatures:
    """One scene's agent-centric arrays; `A` agents, `H` observed steps, `F` future steps."""

    scene_id: str
    agent_index: np.ndarray  # [A] int64, row in scene.agents
    origin: np.ndarray  # [A, 2] float64, world position at the current step
    heading: np.ndarray  # [A] float64, world heading at the current step
    agent_type: np.ndarray  # [A] int64
    focal: np.ndarray  # [A] bool
    history: np.ndarray  # [A, H, 2] float32, per-step displacement in the agent's frame
    history_valid: np.ndarray  # [A, H] bool
    future: np.ndarray  # [A, F, 2] float32, position relative to the origin, agent frame
    future_valid: np.ndarray  # [A, F] bool
    agent_neighbors: np.ndarray  # [A, Ka] int64, index among the scene's A agents, -1 padded
    agent_edge: np.ndarray  # [A, Ka, 4] float32, pose of the neighbour in the centre frame
    lane_vector: np.ndarray  # [A, Kl, 2] float32, segment displacement in the centre frame
    lane_edge: np.ndarray  # [A, Kl, 4] float32, segment midpoint and direction in the centre frame
    lane_attr: np.ndarray  # [A, Kl, 8] uint8 one-hots (a quarter of float32's bytes in the graph cache)
    lane_valid: np.ndarray  # [A, Kl] bool
    global_edge: np.ndarray  # [A, A, 4] float32, pose of agent j in the frame of agent i

    @property
    def num_agents(self) -> int:
        return int(self.agent_index.shape[0])


def _nearest(distance: np.ndarray, radius: float, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the column indices of the `cap` nearest entries within `radius`, and their mask.

    The width is the largest number any row actually needs, so sparse scenes carry little padding.
    """
    within = distance <= radius
    width = min(cap, int(within.sum(axis=1).max(initial=0)))
    if width == 0:
        return np.zeros((distance.shape[0], 0), np.int64), np.zeros((distance.shape[0], 0), bool)
    masked = np.where(within, distance, np.inf)
    if width < distance.shape[1]:
        index = np.argpartition(masked, width - 1, axis=1)[:, :width]
    else:
        index = np.broadcast_to(np.arange(distance.shape[1]), distance.shape).copy()
    return index, np.take_along_axis(within, index, axis=1)


def _pose_features(relative: np.ndarray, relative_heading: np.ndarray) -> np.ndarray:
    return np.concatenate([relative, np.cos(relative_heading)[..., None], np.sin(relative_heading)[..., None]], axis=-1)


def featurise(
    scene: Scene, local_radius: float = 50.0, max_agent_neighbors: int = 32, max_lane_neighbors: int = 96
) -> SceneFeatures:
    """Agent-centric arrays of one scene (see the module docstring)."""
    now, num_observed = scene.current_step, scene.num_observed
    targets = prediction_targets(scene)
    agents = scene.agents
    position = agents.position[targets].astype(np.float64)
    valid = agents.valid[targets]
    origin = position[:, now]
    heading = agents.heading[targets, now].astype(np.float64)
    cos, sin = np.cos(heading), np.sin(heading)

    displacement = to_frame(position[:, 1:num_observed] - position[:, : num_observed - 1], cos, sin)
    history_valid = np.zeros((len(targets), num_observed), bool)
    history_valid[:, 1:] = valid[:, 1:num_observed] & valid[:, : num_observed - 1]
    history = np.zeros((len(targets), num_observed, 2))
    history[:, 1:] = displacement
    history[~history_valid] = 0.0
    future_valid = valid[:, num_observed:]
    future = to_frame(position[:, num_observed:] - origin[:, None], cos, sin)
    future[~future_valid] = 0.0

    # pose of every agent j in the frame of every agent i: shared by the local and global graphs
    offset = origin[None, :, :] - origin[:, None, :]  # [i, j, 2]
    relative = to_frame(offset, cos, sin)
    global_edge = _pose_features(relative, heading[None, :] - heading[:, None])
    distance = np.linalg.norm(offset, axis=-1)
    np.fill_diagonal(distance, np.inf)  # a centre is not its own neighbour
    neighbors, neighbor_valid = _nearest(distance, local_radius, max_agent_neighbors)
    agent_edge = np.take_along_axis(global_edge, neighbors[..., None], axis=1)
    agent_edge[~neighbor_valid] = 0.0
    neighbors = np.where(neighbor_valid, neighbors, -1)

    lane_vector, lane_edge, lane_attr, lane_valid = _lane_features(
        scene, origin, cos, sin, local_radius, max_lane_neighbors
    )
    return SceneFeatures(
        scene_id=scene.scene_id,
        agent_index=targets.astype(np.int64),
        origin=origin,
        heading=heading,
        agent_type=agents.type[targets].astype(np.int64),
        focal=agents.focal[targets].copy(),
        history=history.astype(np.float32),
        history_valid=history_valid,
        future=future.astype(np.float32),
        future_valid=future_valid.copy(),
        agent_neighbors=neighbors.astype(np.int64),
        agent_edge=agent_edge.astype(np.float32),
        lane_vector=lane_vector,
        lane_edge=lane_edge,
        lane_attr=lane_attr,
        lane_valid=lane_valid,
        global_edge=global_edge.astype(np.float32),
    )


def _lane_features(
    scene: Scene,
    origin: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    local_radius: float,
    max_lane_neighbors: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The nearest centerline segments of every centre, in its frame, with their lane attributes."""
    lanes = scene.lanes
    centerline = lanes.centerline.astype(np.float64)
    start, end = centerline[:, :-1], centerline[:, 1:]
    segments_per_lane = max(centerline.shape[1] - 1, 0)
    midpoint = ((start + end) / 2).reshape(-1, 2)
    vector = (end - start).reshape(-1, 2)
    attributes = np.concatenate(
        [
            lanes.is_intersection[:, None].astype(np.float64),
            np.eye(len(TurnDirection))[lanes.turn_direction.astype(np.int64)],
            np.eye(len(TrafficLight))[lanes.traffic_light[:, scene.current_step].astype(np.int64)],
        ],
        axis=1,
    ).reshape(len(lanes), LANE_ATTRIBUTES)
    segment_attributes = np.repeat(attributes, segments_per_lane, axis=0)

    offset = midpoint[None, :, :] - origin[:, None, :]  # [A, S, 2]
    index, valid = _nearest(np.linalg.norm(offset, axis=-1), local_radius, max_lane_neighbors)
    relative = to_frame(np.take_along_axis(offset, index[..., None], axis=1), cos, sin)
    segment_vector = to_frame(vector[index], cos, sin)
    direction = np.arctan2(segment_vector[..., 1], segment_vector[..., 0])
    edge = _pose_features(relative, direction)
    attr = segment_attributes[index]
    for array in (segment_vector, edge, attr):
        array[~valid] = 0.0
    return segment_vector.astype(np.float32), edge.astype(np.float32), attr.astype(np.uint8), valid


@dataclass
class Batch:
    """Scenes collated for the model: `N` agents flattened over `B` scenes, neighbours padded.

    Index tensors point into the flattened agents; padded entries hold 0 and a False mask.
    """

    history: torch.Tensor  # [N, H, 2]
    history_valid: torch.Tensor  # [N, H] bool
    agent_type: torch.Tensor  # [N] int64
    future: torch.Tensor  # [N, F, 2]
    future_valid: torch.Tensor  # [N, F] bool
    focal: torch.Tensor  # [N] bool
    agent_neighbors: torch.Tensor  # [N, Ka] int64
    agent_neighbor_valid: torch.Tensor  # [N, Ka] bool
    agent_edge: torch.Tensor  # [N, Ka, 4]
    lane_vector: torch.Tensor  # [N, Kl, 2]
    lane_edge: torch.Tensor  # [N, Kl, 4]
    lane_attr: torch.Tensor  # [N, Kl, 8]
    lane_valid: torch.Tensor  # [N, Kl] bool
    scene_agents: torch.Tensor  # [N, Amax] int64, every agent of the centre's scene
    scene_agent_valid: torch.Tensor  # [N, Amax] bool, False for padding and the centre itself
    global_edge: torch.Tensor  # [N, Amax, 4]
    origin: torch.Tensor  # [N, 2] float64, world
    heading: torch.Tensor  # [N] float64, world
    scene_index: torch.Tensor  # [N] int64, index of the agent's scene in the caller's scene list
    agent_index: torch.Tensor  # [N] int64, row in scene.agents
    scene_ids: list[str]

    @property
    def num_agents(self) -> int:
        return int(self.history.shape[0])

    def to(self, device: torch.device | str) -> Batch:
        tensors = {f.name: getattr(self, f.name) for f in fields(self)}
        return replace(self, **{k: v.to(device) for k, v in tensors.items() if isinstance(v, torch.Tensor)})


def _pad(arrays: list[np.ndarray], width: int, axis: int, fill: float | bool = 0) -> np.ndarray:
    """Concatenate per-scene arrays along axis 0 after padding `axis` to `width`."""
    padded = []
    for array in arrays:
        pad = [(0, 0)] * array.ndim
        pad[axis] = (0, width - array.shape[axis])
        padded.append(np.pad(array, pad, constant_values=fill))
    return np.concatenate(padded, axis=0)


def collate(items: list[tuple[int, SceneFeatures]]) -> Batch:
    """Pad and flatten `(scene_position, features)` pairs into one `Batch` (a DataLoader `collate_fn`).

    `scene_position` is the scene's index in the caller's list; it becomes `Batch.scene_index`.
    """
    if not items:
        raise ValueError("collate needs at least one scene")
    positions = np.array([position for position, _ in items], np.int64)
    feats = [f for _, f in items]
    counts = np.array([f.num_agents for f in feats])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    max_agents = int(counts.max())
    width_agents = max(f.agent_neighbors.shape[1] for f in feats)
    width_lanes = max(f.lane_valid.shape[1] for f in feats)

    neighbor_valid = _pad([f.agent_neighbors >= 0 for f in feats], width_agents, 1, False)
    neighbors = _pad(
        [np.where(f.agent_neighbors >= 0, f.agent_neighbors + s, 0) for f, s in zip(feats, starts, strict=True)],
        width_agents,
        1,
    )
    scene_agents = _pad(
        [np.broadcast_to(np.arange(c) + s, (c, c)) for c, s in zip(counts, starts, strict=True)], max_agents, 1
    )
    scene_agent_valid = _pad([~np.eye(c, dtype=bool) for c in counts], max_agents, 1, False)

    def cat(name: str) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([getattr(f, name) for f in feats], axis=0))

    def padded(name: str, width: int, fill: float | bool = 0) -> torch.Tensor:
        return torch.from_numpy(_pad([getattr(f, name) for f in feats], width, 1, fill))

    return Batch(
        history=cat("history"),
        history_valid=cat("history_valid"),
        agent_type=cat("agent_type"),
        future=cat("future"),
        future_valid=cat("future_valid"),
        focal=cat("focal"),
        agent_neighbors=torch.from_numpy(neighbors),
        agent_neighbor_valid=torch.from_numpy(neighbor_valid),
        agent_edge=padded("agent_edge", width_agents),
        lane_vector=padded("lane_vector", width_lanes),
        lane_edge=padded("lane_edge", width_lanes),
        lane_attr=padded("lane_attr", width_lanes).float(),
        lane_valid=padded("lane_valid", width_lanes, False),
        scene_agents=torch.from_numpy(scene_agents),
        scene_agent_valid=torch.from_numpy(scene_agent_valid),
        global_edge=padded("global_edge", max_agents),
        origin=cat("origin"),
        heading=cat("heading"),
        scene_index=torch.from_numpy(np.repeat(positions, counts)),
        agent_index=cat("agent_index"),
        scene_ids=[f.scene_id for f in feats],
    )
