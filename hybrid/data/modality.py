"""How many futures a scene allows and whether they interact, for any source: the lane changes its map permits,
the routes its focal agent can take, and whether the focal agent's constant-velocity extrapolation meets another
agent. The synthetic generator picks its focal agents by these rules, and the data card counts them."""

from __future__ import annotations

import numpy as np

from hybrid.data.geometry import points_in_drivable_area, project_to_polylines
from hybrid.data.scene import NO_LANE, Lanes, Scene

MIN_LANE_CHANGE_DISTANCE = 15.0  # metres of travel a one-lane change needs (heading change under ~13°)
INTERACTION_DISTANCE = 1.0  # metres: a CV extrapolation this close to another agent's true future interacts


def lane_change_targets(lanes: Lanes) -> np.ndarray:
    """[L, 2] the (left, right) neighbour an agent on each lane can change into, or NO_LANE.

    A change counts only where the neighbour runs alongside until the road leaves the map: the
    lane, its neighbour and at least one chain of successors to the map's edge keep a neighbour
    on that side and never enter a junction. This is the simulator's own rule (a lane change is
    only made where the shifted route exists to its end), so approaches to a junction, lane drops
    and on-ramps offer no lane change; on real maps it counts through roads only (conservative).
    """
    count = len(lanes)
    targets = np.full((count, 2), NO_LANE, np.int64)
    if count == 0:
        return targets
    successors = lanes.successors.astype(np.int64)
    has_successor = (successors != NO_LANE).any(1)
    safe_successors = np.where(successors == NO_LANE, count, successors)  # `count`: a lane that never persists
    open_lane = np.append(~lanes.is_intersection, False)
    for side, neighbour in enumerate((lanes.left_neighbor, lanes.right_neighbor)):
        neighbour = np.append(neighbour.astype(np.int64), NO_LANE)
        alongside = (neighbour[:count] != NO_LANE) & open_lane[:count] & open_lane[neighbour[:count]]
        persists = alongside & ~has_successor  # fixed point over successor chains, longest chain first
        for _ in range(count):
            grown = alongside & (~has_successor | np.append(persists, False)[safe_successors].any(1))
            if np.array_equal(grown, persists):
                break
            persists = grown
        targets[:, side] = np.where(persists, neighbour[:count], NO_LANE)
    return targets


def focal_route_count(scene: Scene, lane_changes: bool = True) -> int:
    """Distinct routes the focal agent can take within its true future travel distance.

    A route is a lane sequence through the lane graph (one per successor at every branch) plus,
    with `lane_changes`, at most one change into a neighbour from `lane_change_targets`, made on a
    lane that the agent enters with at least `MIN_LANE_CHANGE_DISTANCE` of travel left. The
    multi-modal share of the card counts both; its branch share counts lane-graph branches only.
    Map-free scenes: 1.
    """
    if not scene.has_map:
        return 1
    agents, lanes = scene.agents, scene.lanes
    focal = int(np.flatnonzero(agents.focal)[0])
    now = scene.current_step
    position, heading = agents.position[focal, now], agents.heading[focal, now]
    future = agents.position[focal, now:][agents.valid[focal, now:]]
    budget = float(np.linalg.norm(np.diff(future, axis=0), axis=-1).sum())
    center = lanes.centerline.astype(np.float64)
    distance, projected, tangent = project_to_polylines(position[None].astype(np.float64), center)
    aligned = np.abs(np.angle(np.exp(1j * (tangent[0] - heading)))) < np.pi / 4
    lane = int(np.argmin(np.where(aligned, distance[0], np.inf)))
    lengths = np.linalg.norm(np.diff(center, axis=1), axis=-1)
    driven = np.linalg.norm(center[lane] - projected[0, lane], axis=-1).argmin()  # nearest point on the lane
    remaining = float(lengths[lane, driven:].sum())
    graph = _LaneGraph(lanes.successors, lengths.sum(1), lane_change_targets(lanes))
    return graph.count(lane, budget, remaining, may_change=lane_changes)


class _LaneGraph:
    def __init__(self, successors: np.ndarray, lengths: np.ndarray, changes: np.ndarray) -> None:
        self.successors = [[int(s) for s in row if s != NO_LANE] for row in successors]
        self.lengths = lengths
        self.changes = [[int(n) for n in row if n != NO_LANE] for row in changes]

    def count(self, lane: int, to_travel: float, lane_left: float, may_change: bool) -> int:
        """Routes from a point `lane_left` metres before the end of `lane` with `to_travel` metres to go."""
        routes = 0
        if may_change and to_travel >= MIN_LANE_CHANGE_DISTANCE:
            routes += sum(self.count(n, to_travel, lane_left, may_change=False) for n in self.changes[lane])
        beyond = to_travel - lane_left
        if beyond <= 0 or not self.successors[lane]:
            return routes + 1
        return routes + sum(self.count(n, beyond, float(self.lengths[n]), may_change) for n in self.successors[lane])


def is_interactive(scene: Scene) -> bool:
    """Whether constant-velocity extrapolation of the focal agent leaves the drivable area or comes
    within 1 m of another agent's true future at the same step (works for any source)."""
    focal = int(np.flatnonzero(scene.agents.focal)[0])
    now = scene.current_step
    agents = scene.agents
    steps = np.arange(1, scene.num_future + 1)
    extrapolated = agents.position[focal, now] + steps[:, None] * scene.dt * agents.velocity[focal, now]
    if scene.drivable_area is not None and not points_in_drivable_area(extrapolated, scene.drivable_area).all():
        return True
    others = np.ones(len(agents), bool)
    others[focal] = False
    future = agents.position[others, now + 1 :]  # [A - 1, F, 2]
    close = np.sqrt(((future - extrapolated[None]) ** 2).sum(-1)) < INTERACTION_DISTANCE
    return bool((close & agents.valid[others, now + 1 :]).any())


def interaction_fraction(scenes: list[Scene]) -> float:
    """Share of scenes whose focal agent interacts (see `is_interactive`)."""
    if not scenes:
        raise ValueError("interaction_fraction needs at least one scene")
    return float(np.mean([is_interactive(scene) for scene in scenes]))
