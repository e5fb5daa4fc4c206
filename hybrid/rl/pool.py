"""Episodes the env simulates: one padded record per simulated group, built once from scenes + key positions.

Each group (see `subscene.partition`) becomes fixed-size arrays: the members' start states and key
positions (at most `env.max_group_agents` members), the lane nodes of its sub-scene lanes (nearest lanes
first, `env.points_per_lane` nodes each, at most `env.max_group_lanes` lanes; each agent observes the
`env.max_lanes` of them nearest its own start and key positions), the traffic-light state of each lane
as of the last observed step (held over the episode: the future schedule is not observed), and the
road-boundary segments used for the collision term. The road boundary is a lane's left (right)
boundary where it has no left (right) neighbour, intersection lanes excluded (their boundaries
cross other lanes and are not kerbs); map-free groups have none.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from hybrid.core.geometry import wrap_angle
from hybrid.core.prediction import KeyPositions, joint_mode_order
from hybrid.data.scene import NO_LANE, Scene, TrafficLight
from hybrid.data.state import start_states
from hybrid.rl.config import EnvConfig, RLConfig
from hybrid.rl.subscene import divide, pairs_together, partition

_PASSABLE = np.zeros(len(TrafficLight), np.float32)  # passable state of a lane node, by TrafficLight value
_PASSABLE[[TrafficLight.NONE, TrafficLight.GREEN, TrafficLight.YELLOW]] = (1.0, 1.0, 0.5)


@dataclass(frozen=True)
class EpisodePool:
    """`G` groups padded to `A` = `env.max_group_agents` agents, `Lm` = `env.max_group_lanes` lanes of `P` nodes
    and `B` boundary segments; horizon `H` steps."""

    num_agents: np.ndarray  # [G] int64
    start_position: np.ndarray  # [G, A, 2]
    start_heading: np.ndarray  # [G, A]
    start_velocity: np.ndarray  # [G, A, 2]
    start_yaw_rate: np.ndarray  # [G, A]
    key_positions: np.ndarray  # [G, A, n_key, 2]
    reference: np.ndarray  # [G, 3] x, y, heading of the sub-scene frame (its first agent at the current step)
    node_position: np.ndarray  # [G, Lm, P, 2]
    node_direction: np.ndarray  # [G, Lm, P, 2] unit traffic direction
    node_offset: np.ndarray  # [G, Lm, P, 2] distance to the left and right lane boundary
    lane_passable: np.ndarray  # [G, Lm, H + 1] from the traffic light at the last observed step (held)
    lane_valid: np.ndarray  # [G, Lm] bool
    boundary_start: np.ndarray  # [G, B, 2]
    boundary_end: np.ndarray  # [G, B, 2]
    boundary_valid: np.ndarray  # [G, B] bool
    scene_index: np.ndarray  # [G] int64
    rank: np.ndarray  # [G] int64, joint sample the group was built from (every member's rank-r mode)
    rows: np.ndarray  # [G, A] int64, KeyPositions row of each member (-1 padding)
    # sub-scene member pairs of the (scene, joint sample) kept in one group, and all of them: set on the
    # first group of each (scene, joint sample), zero on the others, so that sums over the pool count each once
    pairs_together: np.ndarray  # [G] int64
    pairs_total: np.ndarray  # [G] int64

    def __len__(self) -> int:
        return int(self.num_agents.shape[0])

    @property
    def share_pairs_together(self) -> float:
        """Share of the paper's sub-scene member pairs simulated in the same group (1.0 when there are none)."""
        total = int(self.pairs_total.sum())
        return 1.0 if total == 0 else float(self.pairs_together.sum() / total)


def build_pool(
    scenes: list[Scene],
    key_positions: KeyPositions,
    env_cfg: EnvConfig,
    rl_cfg: RLConfig,
    ranks: list[int] | None = None,
) -> EpisodePool:
    """Divide every scene into groups for each joint sample in `ranks` (default: all) and pad them.

    Joint sample r puts every agent on its rank-r key-position mode by probability (`joint_mode_order`):
    the agents simulated together in one episode follow modes of the same rank, the pairing that
    `evaluate` scores scene compatibility on.
    """
    steps = np.asarray(key_positions.steps, np.int64)
    if list(steps) != list(rl_cfg.key_steps):
        raise ValueError(f"key positions have steps {steps.tolist()} but rl.key_steps = {rl_cfg.key_steps}")
    horizon = int(steps.max())
    ranks = list(range(key_positions.calibrated.shape[1])) if ranks is None else ranks
    order = joint_mode_order(key_positions.probabilities)  # [N, K] mode of each row at each rank
    records = []
    for scene_index, scene in enumerate(scenes):
        if horizon > scene.num_future:
            raise ValueError(f"scene {scene.scene_id}: rl.key_steps reach step {horizon} > num_future")
        rows = np.flatnonzero(key_positions.scene_index == scene_index)
        if len(rows) == 0:
            continue
        agents = key_positions.agent_index[rows]
        for rank in ranks:
            keys = key_positions.calibrated[rows, order[rows, rank]]
            subscenes = divide(scene, agents, keys, rl_cfg)
            groups = partition(subscenes, keys, env_cfg.max_group_agents)
            together, total = pairs_together(subscenes, groups)
            for index, group in enumerate(groups):
                record = _group_record(
                    scene,
                    scene_index,
                    rank,
                    rows[group.rows],
                    agents[group.rows],
                    keys[group.rows],
                    group.lanes,
                    horizon,
                    env_cfg,
                )
                record["pairs_together"] = np.int64(together if index == 0 else 0)
                record["pairs_total"] = np.int64(total if index == 0 else 0)
                records.append(record)
    if not records:
        raise ValueError("no agents to simulate: the key positions name no agent of these scenes")
    return EpisodePool(**{f.name: np.stack([r[f.name] for r in records]) for f in fields(EpisodePool)})


def scene_dt(scenes: list[Scene]) -> float:
    """The one sampling interval of the scenes a pool is built from: the env steps at it."""
    rates = {scene.dt for scene in scenes}
    if len(rates) != 1:
        raise ValueError(f"scenes mix sampling intervals {sorted(rates)}; the env needs one dt")
    return rates.pop()


def _yaw_rate(scene: Scene, agents: np.ndarray) -> np.ndarray:
    current = scene.current_step
    if current == 0:
        return np.zeros(len(agents), np.float32)
    both_valid = scene.agents.valid[agents, current] & scene.agents.valid[agents, current - 1]
    turn = wrap_angle(scene.agents.heading[agents, current] - scene.agents.heading[agents, current - 1])
    return np.where(both_valid, turn / scene.dt, 0.0).astype(np.float32)


def _group_record(
    scene: Scene,
    scene_index: int,
    rank: int,
    rows: np.ndarray,
    agents: np.ndarray,
    keys: np.ndarray,
    lanes: np.ndarray,
    horizon: int,
    cfg: EnvConfig,
) -> dict[str, np.ndarray]:
    max_agents, points = cfg.max_group_agents, cfg.points_per_lane
    max_lanes = cfg.max_group_lanes
    count = len(agents)
    current = scene.current_step
    start = start_states(scene, agents)  # the estimate the metric's handover check starts from too
    position, heading = start.position.astype(np.float32), start.heading.astype(np.float32)

    def pad_agents(values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        out = np.full((max_agents, *values.shape[1:]), fill, values.dtype)
        out[:count] = values
        return out

    record = {
        "num_agents": np.int64(count),
        "start_position": pad_agents(position),
        "start_heading": pad_agents(heading),
        "start_velocity": pad_agents(start.velocity.astype(np.float32)),
        "start_yaw_rate": pad_agents(_yaw_rate(scene, agents)),
        "key_positions": pad_agents(keys.astype(np.float32)),
        "reference": np.array([position[0, 0], position[0, 1], heading[0]], np.float32),
        "scene_index": np.int64(scene_index),
        "rank": np.int64(rank),
        "rows": pad_agents(rows.astype(np.int64), -1),
    }
    resample = np.linspace(0, scene.lanes.centerline.shape[1] - 1, points).round().astype(np.int64)
    center = scene.lanes.centerline[lanes][:, resample]  # [m, points, 2]
    anchors = np.concatenate([position[:, None], keys], axis=1).reshape(-1, 2)
    nearness = np.linalg.norm(center[:, :, None] - anchors[None, None], axis=-1).min(axis=(1, 2))
    lanes = lanes[np.argsort(nearness, kind="stable")[:max_lanes]]
    center = scene.lanes.centerline[lanes][:, resample]
    left = scene.lanes.left_boundary[lanes][:, resample]
    right = scene.lanes.right_boundary[lanes][:, resample]
    tangent = np.diff(center, axis=1)
    tangent = np.concatenate([tangent, tangent[:, -1:]], axis=1)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=-1, keepdims=True), 1e-6)
    offset = np.stack([np.linalg.norm(left - center, axis=-1), np.linalg.norm(right - center, axis=-1)], axis=-1)
    # the light as of the last observed step, held over the episode: the DL stage sees no more (features.py), and
    # the future schedule would leak what the drivers of the ground truth reacted to
    lights = np.repeat(scene.lanes.traffic_light[lanes][:, current : current + 1], horizon + 1, axis=1)  # [m, H + 1]

    def pad_lanes(values: np.ndarray) -> np.ndarray:
        out = np.zeros((max_lanes, *values.shape[1:]), np.float32)
        out[: len(values)] = values
        return out

    record.update(
        node_position=pad_lanes(center),
        node_direction=pad_lanes(tangent),
        node_offset=pad_lanes(offset),
        lane_passable=pad_lanes(_PASSABLE[lights]),
        lane_valid=np.arange(max_lanes) < len(lanes),
    )

    outer = ~scene.lanes.is_intersection[lanes]
    left_kerb = outer & (scene.lanes.left_neighbor[lanes] == NO_LANE)
    right_kerb = outer & (scene.lanes.right_neighbor[lanes] == NO_LANE)
    kerbs = np.concatenate([left[left_kerb], right[right_kerb]], axis=0)  # [k, points, 2]
    max_segments = 2 * max_lanes * (points - 1)
    num_segments = kerbs.shape[0] * (points - 1)
    boundary_start = np.zeros((max_segments, 2), np.float32)
    boundary_end = np.zeros((max_segments, 2), np.float32)
    boundary_start[:num_segments] = kerbs[:, :-1].reshape(-1, 2)
    boundary_end[:num_segments] = kerbs[:, 1:].reshape(-1, 2)
    record.update(
        boundary_start=boundary_start,
        boundary_end=boundary_end,
        boundary_valid=np.arange(max_segments) < num_segments,
    )
    return record
