"""Sub-scene division (paper Sec. III-C) and the partition of a scene's agents into simulated groups.

Key lanelets of an agent are the lanes associated with its key positions: the nearest lane within
`rl.lane_radius` whose direction agrees (within `rl.lane_heading_tolerance`) with the agent's motion
toward that key position. The sub-scene of a target agent holds
  1. its key lanelets, the lanes directly connected to them (predecessors, successors, left and right
     neighbours) and the agents on those lanes (at their current or key positions);
  2. the agents whose key positions come within `rl.interaction_radius` of the target's (same key
     step), with the lanes under them.
Without lanes (map-free scenes) a sub-scene is made of the agents of rule 2 alone.

Simulation needs every agent in exactly one group. `partition` merges sub-scenes with union-find:
the pairs (target, member) are taken closest first (distance between key positions), and two groups
are merged only if the result has at most `max_agents` agents (`env.max_group_agents`); a group's lanes
are the union of its members' sub-scene lanes. `pairs_together` counts how many of the sub-scene member
pairs a partition keeps in one group: a pair split over two groups neither sees each other nor enters
each other's collision term or group mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.core.prediction import KeyPositions
from hybrid.data.geometry import project_to_polylines
from hybrid.data.scene import NO_LANE, Scene, prediction_targets
from hybrid.rl.config import RLConfig

_MIN_DISPLACEMENT = 0.5  # m, below this the motion toward a key position has no reliable direction


@dataclass(frozen=True)
class SubScenes:
    """Sub-scenes of `N` target agents of one scene (one key-position mode)."""

    members: np.ndarray  # [N, N] bool, members[i, j]: agent j is in the sub-scene of agent i (diagonal set)
    lanes: np.ndarray  # [N, L] bool, lanes of each sub-scene
    key_lanes: np.ndarray  # [N, n_key] int, lane of each key position (NO_LANE where none)


@dataclass(frozen=True)
class Group:
    """One simulated group: rows of the agents passed to `partition` and the lanes of their sub-scenes."""

    rows: np.ndarray  # [n] int64, indices into the agents passed to `partition`
    lanes: np.ndarray  # [m] int64, lane indices in the scene


def ground_truth_key_positions(scenes: list[Scene], steps: list[int] | np.ndarray) -> KeyPositions:
    """One mode (K = 1) of key positions taken from the true future at the 1-based future `steps`.

    Agents whose track is invalid at a key step get a constant-velocity extrapolation from their last
    valid state at or before that step (the current step is always valid for prediction targets).
    """
    steps = np.asarray(steps, np.int64)
    rows, scene_rows, agent_rows = [], [], []
    for scene_index, scene in enumerate(scenes):
        if steps.max() > scene.num_future:
            raise ValueError(
                f"scene {scene.scene_id}: key step {int(steps.max())} is beyond num_future = {scene.num_future}"
            )
        agents = prediction_targets(scene)
        current = scene.current_step
        valid = scene.agents.valid[agents, current:]  # [n, F + 1]
        step_index = np.arange(valid.shape[1])
        last_valid = np.maximum.accumulate(np.where(valid, step_index, 0), axis=1)[:, steps]  # [n, n_key]
        base = scene.agents.position[agents[:, None], current + last_valid]
        velocity = scene.agents.velocity[agents[:, None], current + last_valid]
        elapsed = (steps[None, :] - last_valid) * scene.dt
        rows.append(base + velocity * elapsed[..., None])
        scene_rows.append(np.full(len(agents), scene_index, np.int64))
        agent_rows.append(agents.astype(np.int64))
    positions = (
        np.concatenate(rows)[:, None].astype(np.float32) if rows else np.zeros((0, 1, len(steps), 2), np.float32)
    )
    return KeyPositions(
        raw=positions,
        calibrated=positions.copy(),
        probabilities=np.ones(positions.shape[:2], np.float32),
        scene_index=np.concatenate(scene_rows) if rows else np.zeros(0, np.int64),
        agent_index=np.concatenate(agent_rows) if rows else np.zeros(0, np.int64),
        steps=steps,
    )


def associate_lanes(scene: Scene, points: np.ndarray, directions: np.ndarray, cfg: RLConfig) -> np.ndarray:
    """Nearest lane with agreeing direction for each of [M] points with unit `directions` ([M, 2]); NO_LANE if none."""
    if len(scene.lanes) == 0 or len(points) == 0:
        return np.full(len(points), NO_LANE, np.int64)
    distance, _, heading = project_to_polylines(points, scene.lanes.centerline)
    agreement = np.cos(heading) * directions[:, :1] + np.sin(heading) * directions[:, 1:]
    usable = (agreement >= np.cos(np.deg2rad(cfg.lane_heading_tolerance)) - 1e-9) & (distance <= cfg.lane_radius)
    distance = np.where(usable, distance, np.inf)
    nearest = distance.argmin(axis=1)
    return np.where(np.isfinite(distance.min(axis=1)), nearest, NO_LANE).astype(np.int64)


def lane_adjacency(scene: Scene) -> np.ndarray:
    """[L, L] bool: lane m is a predecessor, successor, left or right neighbour of lane l (or the reverse)."""
    lanes = scene.lanes
    count = len(lanes)
    adjacency = np.zeros((count, count), bool)
    linked = [lanes.predecessors, lanes.successors, lanes.left_neighbor[:, None], lanes.right_neighbor[:, None]]
    for links in linked:
        source, slot = np.nonzero(links != NO_LANE)
        adjacency[source, links[source, slot]] = True
    return adjacency | adjacency.T


def divide(scene: Scene, agents: np.ndarray, key_positions: np.ndarray, cfg: RLConfig) -> SubScenes:
    """Sub-scenes of the `agents` of `scene` given one mode of their key positions ([N, n_key, 2])."""
    count, num_keys = key_positions.shape[:2]
    current = scene.current_step
    position = scene.agents.position[agents, current]
    heading = scene.agents.heading[agents, current]
    previous = np.concatenate([position[:, None], key_positions[:, :-1]], axis=1)
    motion = key_positions - previous
    length = np.linalg.norm(motion, axis=-1, keepdims=True)
    own = np.stack([np.cos(heading), np.sin(heading)], axis=-1)[:, None].repeat(num_keys, axis=1)
    key_direction = np.where(length > _MIN_DISPLACEMENT, motion / np.maximum(length, 1e-9), own)
    points = np.concatenate([position[:, None], key_positions], axis=1).reshape(-1, 2)
    directions = np.concatenate([own[:, :1], key_direction], axis=1).reshape(-1, 2)
    lane_of = associate_lanes(scene, points, directions, cfg).reshape(count, num_keys + 1)

    num_lanes = len(scene.lanes)
    on_lane = np.zeros((count, num_lanes), bool)  # agent is on the lane at its current or a key position
    agent_rows, position_cols = np.nonzero(lane_of != NO_LANE)
    on_lane[agent_rows, lane_of[agent_rows, position_cols]] = True
    key_lane = np.zeros((count, num_lanes), bool)
    agent_rows, key_cols = np.nonzero(lane_of[:, 1:] != NO_LANE)
    key_lane[agent_rows, lane_of[agent_rows, 1 + key_cols]] = True

    topological_lanes = key_lane | ((key_lane.astype(np.int32) @ lane_adjacency(scene)) > 0)
    topological_agents = (topological_lanes.astype(np.int32) @ on_lane.T.astype(np.int32)) > 0
    interactive = key_distance(key_positions) < cfg.interaction_radius
    members = topological_agents | interactive | np.eye(count, dtype=bool)
    lanes = topological_lanes | ((interactive.astype(np.int32) @ on_lane.astype(np.int32)) > 0)
    return SubScenes(members=members, lanes=lanes, key_lanes=lane_of[:, 1:])


def key_distance(key_positions: np.ndarray) -> np.ndarray:
    """[N, N] smallest distance between the key positions of two agents at the same key step."""
    difference = key_positions[:, None] - key_positions[None]
    return np.linalg.norm(difference, axis=-1).min(axis=-1)


def member_pairs(subscenes: SubScenes) -> tuple[np.ndarray, np.ndarray]:
    """The unordered sub-scene member pairs (i < j: j in the sub-scene of i, or i in that of j)."""
    return np.nonzero(np.triu(subscenes.members | subscenes.members.T, k=1))


def pairs_together(subscenes: SubScenes, groups: list[Group]) -> tuple[int, int]:
    """`(together, total)`: sub-scene member pairs that `groups` simulate in the same group, of all pairs."""
    group_of = np.full(subscenes.members.shape[0], -1, np.int64)
    for index, group in enumerate(groups):
        group_of[group.rows] = index
    first, second = member_pairs(subscenes)
    return int((group_of[first] == group_of[second]).sum()), int(first.size)


def partition(subscenes: SubScenes, key_positions: np.ndarray, max_agents: int) -> list[Group]:
    """Every agent in exactly one group: union-find over sub-scene memberships, closest pairs first, capped."""
    count = subscenes.members.shape[0]
    parent = np.arange(count)
    size = np.ones(count, np.int64)

    def find(node: int) -> int:
        while parent[node] != node:
            parent[node] = parent[parent[node]]
            node = parent[node]
        return node

    first, second = member_pairs(subscenes)
    order = np.argsort(key_distance(key_positions)[first, second], kind="stable")
    for i, j in zip(first[order].tolist(), second[order].tolist(), strict=True):
        root_i, root_j = find(i), find(j)
        if root_i != root_j and size[root_i] + size[root_j] <= max_agents:
            parent[root_j] = root_i
            size[root_i] += size[root_j]
    roots = np.array([find(node) for node in range(count)], np.int64)
    groups = []
    for root in np.unique(roots):
        rows = np.flatnonzero(roots == root)
        lanes = np.flatnonzero(subscenes.lanes[rows].any(axis=0))
        groups.append(Group(rows=rows, lanes=lanes))
    return groups
