"""Interactive traffic on `RoadMap`s, vectorised over scenes and agents.

Agents drive along routes through the lane graph in 1-D arc-length coordinates (route station
`s`, lateral offset `d`): IDM car following, stopping at red lights, yielding at unsignalised
junctions and merges, and gap-accepting lane changes on multi-lane roads. The 1-D plan is then
mapped to x/y and tracked by a kinematic single-track (bicycle) model with pure-pursuit
steering, which gives positions, headings and velocities that are physically consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.data.scene import AgentType, TrafficLight
from hybrid.data.synthetic.maps import LANE_POINTS, RoadMap

MAX_SHIFT = 3  # lane changes reach at most this many lanes left or right of the route's own lane
_SHIFTS = 2 * MAX_SHIFT + 1
CLEAR_DISTANCE = 6.0  # metres past a conflict point after which an agent no longer blocks it
LANE_CHANGE_EVERY = 5  # steps between lane-change decisions
LATERAL_SPEED = 1.2  # m/s, top lateral speed of a lane change
LOOKAHEAD_S = 0.8  # pure-pursuit lookahead, seconds of the planned path
MAX_STEER = 0.6  # radians
MIN_START_DISTANCE = 5.0  # metres between agent centres at the first step


@dataclass(frozen=True)
class Drivers:
    """Per-agent vehicle and IDM parameters, [A] each."""

    type: np.ndarray  # int8 AgentType
    length: np.ndarray
    speed_factor: np.ndarray  # desired speed as a share of the lane's speed limit
    max_accel: np.ndarray
    comfort_decel: np.ndarray
    headway: np.ndarray  # seconds
    min_gap: np.ndarray  # metres


@dataclass(frozen=True)
class Routes:
    """Lane sequences, padded with the sentinel lane `L`; `start` is each lane's station on the route."""

    lanes: np.ndarray  # [A, M] int
    start: np.ndarray  # [A, M] float, +inf on padding
    end: np.ndarray  # [A] route length


@dataclass(frozen=True)
class Plan:
    """The simulated 1-D motion and what the scene assembly needs to know about it."""

    station: np.ndarray  # [T, A]
    speed: np.ndarray  # [T, A]
    lateral: np.ndarray  # [T, A]
    on_map: np.ndarray  # [T, A] bool, false once the agent has driven off the end of its route
    lane: np.ndarray  # [T, A] lane the agent occupies (after lane changes)


def sample_drivers(count: int, rng: np.random.Generator, gap_scale: float = 1.0) -> Drivers:
    """Vehicle types and IDM parameters; `gap_scale` multiplies every time headway and minimum gap
    (below 1: the tight following and short queues of the dense preset)."""
    kind = rng.choice(3, size=count, p=[0.9, 0.05, 0.05])
    agent_type = np.array([AgentType.VEHICLE, AgentType.BUS, AgentType.MOTORCYCLIST], np.int8)[kind]
    length = np.select([kind == 1, kind == 2], [rng.uniform(10.0, 12.5, count), rng.uniform(2.0, 2.4, count)])
    length = np.where(kind == 0, rng.uniform(4.2, 5.2, count), length)
    slow = rng.random(count) < 0.12
    factor = np.where(slow, rng.uniform(0.35, 0.65, count), rng.uniform(0.8, 1.15, count))
    factor = np.where(kind == 1, np.minimum(factor, 0.8), factor)
    return Drivers(
        type=agent_type,
        length=length,
        speed_factor=factor,
        max_accel=np.where(kind == 1, 0.8, rng.uniform(1.2, 2.2, count)),
        comfort_decel=rng.uniform(1.8, 3.0, count),
        headway=gap_scale * rng.uniform(1.0, 1.8, count),
        min_gap=gap_scale * rng.uniform(2.0, 3.0, count),
    )


def spawn(
    road: RoadMap,
    min_agents: int,
    max_agents: int,
    density: float,
    rng: np.random.Generator,
    gap_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, Drivers]:
    """Starting lanes, stations along them and drivers; centres at least a vehicle length apart.

    The count follows the map's lane length and a random traffic density, clipped to
    [min_agents, max_agents]; fewer are placed only if the map cannot hold that many.
    """
    weight = road.length * np.where(road.is_intersection, 0.3, 1.0)
    spacing = rng.uniform(14.0, 32.0) / max(density, 1e-6)
    wanted = int(np.clip(round(weight.sum() / spacing), min_agents, max_agents))
    num_candidates = 3 * wanted + 8
    lane = rng.choice(len(road), size=num_candidates, p=weight / weight.sum())
    local = rng.uniform(0.0, 1.0, num_candidates) * road.length[lane]
    drivers = sample_drivers(num_candidates, rng, gap_scale)
    position = np.clip(local / road.length[lane], 0.0, 1.0) * (LANE_POINTS - 1)
    index = np.minimum(position.astype(int), LANE_POINTS - 2)
    frac = (position - index)[:, None]
    xy = (1 - frac) * road.centerline[lane, index] + frac * road.centerline[lane, index + 1]
    dx, dy = xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1]
    half = 0.5 * drivers.length
    too_close = dx * dx + dy * dy < np.maximum(MIN_START_DISTANCE, half[:, None] + half[None, :] + 1.0) ** 2
    blocked = np.zeros(num_candidates, bool)
    chosen = []
    for i in range(num_candidates):
        if not blocked[i]:
            chosen.append(i)
            blocked |= too_close[i]
            if len(chosen) == wanted:
                break
    chosen = np.array(chosen)
    picked = Drivers(**{name: getattr(drivers, name)[chosen] for name in Drivers.__dataclass_fields__})
    return lane[chosen], local[chosen], picked


def sample_routes(road: RoadMap, first_lane: np.ndarray, rng: np.random.Generator) -> Routes:
    """Routes from `first_lane` to the edge of the map, a uniformly random successor at every branch."""
    sentinel = len(road)
    paths = []
    for lane in first_lane:
        path = [int(lane)]
        while road.successors[path[-1]]:
            options = road.successors[path[-1]]
            path.append(options[int(rng.integers(len(options)))] if len(options) > 1 else options[0])
        paths.append(path)
    width = max(len(p) for p in paths)
    lanes = np.full((len(paths), width), sentinel)
    for i, p in enumerate(paths):
        lanes[i, : len(p)] = p
    lengths = np.append(road.length, np.inf)[lanes]
    start = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(lengths, axis=1)[:, :-1]], axis=1)
    start = np.where(lanes == sentinel, np.inf, start)
    return Routes(lanes=lanes, start=start, end=np.where(lanes == sentinel, 0.0, lengths).sum(1))


@dataclass(frozen=True)
class Setup:
    """Everything random about one scene's traffic, drawn from that scene's own generator."""

    road: RoadMap
    lights: np.ndarray  # [L, T] int8 TrafficLight
    routes: Routes
    drivers: Drivers
    station: np.ndarray  # [A] starting station on the route
    spontaneous: np.ndarray  # [T, A] bool, lane changes made on a whim when safe


@dataclass(frozen=True)
class Motion:
    """One scene's simulated traffic: the 1-D plan and the bicycle-tracked world motion."""

    plan: Plan
    position: np.ndarray  # [A, T, 2]
    heading: np.ndarray  # [A, T]
    speed: np.ndarray  # [A, T]


def simulate(setups: list[Setup], num_steps: int, dt: float) -> list[Motion]:
    """Simulate several scenes at once; each result depends only on its own `Setup`.

    Scenes are padded to a common number of agents, lanes, route lanes and conflicts; padding
    is invisible to every rule, and the per-step maths is elementwise or an exact reduction
    (min, argmin, any), so a scene comes out bit-identical whichever batch it is simulated in.
    """
    batch = _Batch(setups, num_steps)
    model = _Model(batch)
    shape = batch.station.shape
    s = batch.station.copy()
    lateral = np.zeros(shape)
    target = np.zeros(shape)
    on_map = batch.present & (s < batch.end)
    state = model.observe(s, lateral, on_map, 0)
    speed = np.minimum(model.desired_speed(s), model.safe_speed(state, s))
    record = {key: np.empty((num_steps, *shape)) for key in ("station", "speed", "lateral")}
    record_on_map = np.empty((num_steps, *shape), bool)
    record_lane = np.empty((num_steps, *shape), int)
    for t in range(num_steps):
        state = model.observe(s, lateral, on_map, t)
        record["station"][t], record["speed"][t], record["lateral"][t] = s, speed, lateral
        record_on_map[t], record_lane[t] = on_map, state.lane
        accel = model.acceleration(state, s, speed)
        if model.any_lane_change and t % LANE_CHANGE_EVERY == 0:
            target = model.lane_change(state, s, speed, lateral, target, accel, batch.spontaneous[t])
        new_speed = np.maximum(speed + accel * dt, 0.0)
        stretch = 1.0 / np.clip(1.0 - state.curvature * lateral, 0.5, 2.0)  # offset lanes are longer or shorter
        s = s + 0.5 * (speed + new_speed) * dt * stretch
        lateral = lateral + np.clip(target - lateral, -LATERAL_SPEED * dt, LATERAL_SPEED * dt)
        speed = new_speed
        on_map &= s < batch.end
    reference, path_heading = _plan_positions(batch, record["station"], record["lateral"])
    speed_track = np.moveaxis(record["speed"], 0, -1)
    position, heading, tracked_speed = _track_with_bicycle(reference, speed_track, path_heading, batch.length, dt)
    motions = []
    for b, setup in enumerate(setups):
        n = len(setup.station)
        plan = Plan(
            station=record["station"][:, b, :n],
            speed=record["speed"][:, b, :n],
            lateral=record["lateral"][:, b, :n],
            on_map=record_on_map[:, b, :n],
            lane=np.where(record_lane[:, b, :n] == batch.sentinel, -1, record_lane[:, b, :n]),
        )
        motions.append(Motion(plan, position[b, :n], heading[b, :n], tracked_speed[b, :n]))
    return motions


class _Batch:
    """Padded arrays of B scenes: agents [B, A], lanes [B, L + 1] with a shared sentinel lane L."""

    def __init__(self, setups: list[Setup], num_steps: int) -> None:
        num_scenes = len(setups)
        num_agents = max(len(s.station) for s in setups)
        num_lanes = max(len(s.road) for s in setups)
        num_route = max(s.routes.lanes.shape[1] for s in setups)
        num_conflicts = max(1, max(len(s.road.conflicts) for s in setups))
        self.sentinel = sentinel = num_lanes
        lanes = num_lanes + 1
        self.centerline = np.zeros((num_scenes, lanes, LANE_POINTS, 2))
        self.normal = np.zeros((num_scenes, lanes, LANE_POINTS, 2))
        self.curvature = np.zeros((num_scenes, lanes, LANE_POINTS))
        self.lane_length = np.ones((num_scenes, lanes))
        self.width = np.full((num_scenes, lanes), 3.5)
        self.speed_limit = np.full((num_scenes, lanes), np.inf)
        self.lane_change = np.zeros((num_scenes, lanes), bool)
        self.lights = np.zeros((num_scenes, lanes, num_steps), np.int8)
        self.shift = np.full((num_scenes, lanes, _SHIFTS), sentinel)
        self.route_lanes = np.full((num_scenes, num_agents, num_route), sentinel)
        self.route_start = np.full((num_scenes, num_agents, num_route), np.inf)
        self.route_start[:, :, 0] = 0.0  # padding agents sit at the start of the sentinel lane
        self.end = np.zeros((num_scenes, num_agents))
        self.station = np.zeros((num_scenes, num_agents))
        self.present = np.zeros((num_scenes, num_agents), bool)
        self.spontaneous = np.zeros((num_steps, num_scenes, num_agents), bool)
        defaults = {
            "length": 4.5,
            "speed_factor": 1.0,
            "max_accel": 1.0,
            "comfort_decel": 2.0,
            "headway": 1.5,
            "min_gap": 2.0,
        }
        self.drivers = {key: np.full((num_scenes, num_agents), value) for key, value in defaults.items()}
        self.yield_lane = np.full((num_scenes, num_conflicts), sentinel)
        self.priority_lane = np.full((num_scenes, num_conflicts), sentinel)
        self.s_yield = np.zeros((num_scenes, num_conflicts))
        self.s_priority = np.zeros((num_scenes, num_conflicts))
        self.stop_s = np.zeros((num_scenes, num_conflicts))
        self.merge = np.zeros((num_scenes, num_conflicts), bool)
        self.time_gap = np.ones((num_scenes, num_conflicts))
        for b, setup in enumerate(setups):
            self._fill(b, setup)
        self.length = self.drivers["length"]
        self._route_frames()

    def _fill(self, b: int, setup: Setup) -> None:
        road, count, sentinel = setup.road, len(setup.road), self.sentinel
        self.centerline[b, :count] = road.centerline
        self.normal[b, :count] = road.normal
        self.curvature[b, :count] = road.curvature
        self.lane_length[b, :count] = road.length
        self.width[b, :count] = road.width
        self.speed_limit[b, :count] = road.speed_limit
        self.lane_change[b, :count] = road.lane_change
        self.lights[b, :count] = setup.lights
        left = np.append(np.where(road.left_neighbor >= 0, road.left_neighbor, sentinel), sentinel)
        right = np.append(np.where(road.right_neighbor >= 0, road.right_neighbor, sentinel), sentinel)
        index = np.append(np.arange(count), sentinel)  # the scene's lanes, then the sentinel
        shift = np.full((count + 1, _SHIFTS), sentinel)
        shift[:, MAX_SHIFT] = index
        lookup_left = np.full(sentinel + 1, sentinel)
        lookup_left[index] = left
        lookup_right = np.full(sentinel + 1, sentinel)
        lookup_right[index] = right
        for k in range(1, MAX_SHIFT + 1):
            shift[:, MAX_SHIFT + k] = lookup_left[shift[:, MAX_SHIFT + k - 1]]
            shift[:, MAX_SHIFT - k] = lookup_right[shift[:, MAX_SHIFT - k + 1]]
        self.shift[b, :count] = shift[:count]
        n, m = setup.routes.lanes.shape
        route = setup.routes.lanes
        self.route_lanes[b, :n, :m] = np.where(route == count, sentinel, route)
        self.route_start[b, :n, :m] = setup.routes.start
        self.end[b, :n] = setup.routes.end
        self.station[b, :n] = setup.station
        self.present[b, :n] = True
        self.spontaneous[:, b, :n] = setup.spontaneous
        for key in self.drivers:
            self.drivers[key][b, :n] = getattr(setup.drivers, key)
        c = road.conflicts
        k = len(c)
        self.yield_lane[b, :k], self.priority_lane[b, :k] = c.yield_lane, c.priority_lane
        self.s_yield[b, :k], self.s_priority[b, :k], self.stop_s[b, :k] = c.s_yield, c.s_priority, c.stop_s
        self.merge[b, :k], self.time_gap[b, :k] = c.merge, c.time_gap

    def _route_frames(self) -> None:
        """Where each lane sits on each agent's route, for every lateral shift of that route.

        `offset[b, a, k, l]` is the station on agent a's route of lane l when the route is shifted
        k lanes sideways (NaN when l is not on it), `scale[b, a, k, l]` the length of the route lane
        it replaces: another agent at fraction f of lane l is at station offset + f · scale.
        """
        num_scenes, num_agents, _ = self.route_lanes.shape
        scene = np.arange(num_scenes)[:, None, None]
        shifted = self.shift[scene, self.route_lanes]  # [B, A, M, shifts]
        b4, a4 = scene[..., None], np.arange(num_agents)[None, :, None, None]
        k4 = np.arange(_SHIFTS)[None, None, None, :]
        lanes = self.sentinel + 1
        self.offset = np.full((num_scenes, num_agents, _SHIFTS, lanes), np.nan)
        self.scale = np.full_like(self.offset, np.nan)
        self.offset[b4, a4, k4, shifted] = np.broadcast_to(self.route_start[..., None], shifted.shape)
        route_length = self.lane_length[scene, self.route_lanes]
        self.scale[b4, a4, k4, shifted] = np.broadcast_to(route_length[..., None], shifted.shape)
        self.offset[..., self.sentinel] = np.nan
        # a shift is usable from route index m on if every later lane has that neighbour and allows changes
        padding = (self.route_lanes == self.sentinel)[..., None]
        usable = padding | ((shifted != self.sentinel) & self.lane_change[b4, shifted])
        usable[..., MAX_SHIFT] = True
        self.usable_from = np.flip(np.logical_and.accumulate(np.flip(usable, axis=2), axis=2), axis=2)


@dataclass
class _State:
    """What every rule needs at one step, [B, A] unless noted."""

    base_lane: np.ndarray  # lane of the route at the agent's station
    route_index: np.ndarray
    shift: np.ndarray  # lanes changed so far (positive: left)
    lane: np.ndarray  # lane occupied (the sentinel once off the map)
    fraction: np.ndarray  # share of the base lane driven
    curvature: np.ndarray
    rows: np.ndarray  # [B·A·(L + 1), 2] route frame rows of the agents' current shifts
    ahead: np.ndarray  # [B, A, A] station of agent j on agent i's shifted route minus i's station, or NaN
    time: int


class _Model:
    """The driving rules, vectorised over scenes and agents."""

    def __init__(self, batch: _Batch) -> None:
        self.batch = batch
        num_scenes, num_agents = batch.station.shape
        self.scene = np.arange(num_scenes)[:, None]
        self.agent = np.arange(num_agents)[None, :]
        self.d = batch.drivers
        self.half = 0.5 * batch.length
        self.root = 2.0 * np.sqrt(self.d["max_accel"] * self.d["comfort_decel"])
        self.diagonal = np.arange(num_agents)
        # route frames as rows (b, a, shift) of [L + 1, (offset, scale)]; a step picks one row per agent
        self.lanes = batch.sentinel + 1
        self.frames = np.stack([batch.offset, batch.scale], axis=-1).reshape(-1, self.lanes, 2)
        self.agent_rows = (self.scene * num_agents + self.agent) * _SHIFTS
        self.row_starts = (np.arange(num_scenes * num_agents) * self.lanes).reshape(num_scenes, num_agents)
        # route arrays with the short route axis first: reductions over a leading axis are elementwise
        self.route_lanes = np.moveaxis(batch.route_lanes, 2, 0).copy()  # [M, B, A]
        self.route_start = np.moveaxis(batch.route_start, 2, 0).copy()
        self.route_limit = batch.speed_limit[self.scene, self.route_lanes]
        lane_end = np.concatenate([self.route_start[1:], np.full((1, num_scenes, num_agents), np.inf)])
        self.route_end = np.minimum(lane_end, batch.end)
        # conflicts as [C, B, 1], to broadcast against [B, A]
        self.yield_lane, self.priority_lane = batch.yield_lane.T[..., None], batch.priority_lane.T[..., None]
        self.s_yield, self.s_priority = batch.s_yield.T[..., None], batch.s_priority.T[..., None]
        self.stop_s, self.merge, self.time_gap = (
            batch.stop_s.T[..., None],
            batch.merge.T[..., None],
            batch.time_gap.T[..., None],
        )
        self.scene_row = np.arange(num_scenes)[None, :]
        self.signalised = bool((batch.lights != TrafficLight.NONE).any())
        self.has_conflicts = bool((batch.yield_lane != batch.sentinel).any())
        self.any_lane_change = bool(batch.lane_change.any())

    def observe(self, s: np.ndarray, lateral: np.ndarray, on_map: np.ndarray, t: int) -> _State:
        b = self.batch
        route_index = np.maximum((self.route_start <= s).sum(0) - 1, 0)
        base = b.route_lanes[self.scene, self.agent, route_index]
        local = s - b.route_start[self.scene, self.agent, route_index]
        shift = np.clip(np.rint(lateral / b.width[self.scene, base]).astype(int), -MAX_SHIFT, MAX_SHIFT)
        lane = np.where(on_map, b.shift[self.scene, base, shift + MAX_SHIFT], b.sentinel)
        fraction = local / b.lane_length[self.scene, base]
        point = np.rint(np.clip(fraction, 0.0, 1.0) * (LANE_POINTS - 1)).astype(int)
        curvature = b.curvature[self.scene, base, point]
        rows = self._frame_rows(shift)
        ahead = self._stations(rows, lane, fraction) - s[..., None]
        return _State(base, route_index, shift, lane, fraction, curvature, rows, ahead, t)

    def _frame_rows(self, shift: np.ndarray) -> np.ndarray:
        """[B·A·(L + 1), 2]: (offset, scale) of every lane on each agent's route shifted by `shift` lanes."""
        return self.frames[(self.agent_rows + shift + MAX_SHIFT).ravel()].reshape(-1, 2)

    def _stations(self, rows: np.ndarray, lane: np.ndarray, fraction: np.ndarray) -> np.ndarray:
        """[B, A, A]: station of every agent j on agent i's (shifted) route, from `_frame_rows`."""
        pair = rows.take(self.row_starts[..., None] + lane[:, None, :], axis=0)
        stations = pair[..., 0] + fraction[:, None, :] * pair[..., 1]
        stations[:, self.diagonal, self.diagonal] = np.nan
        return stations

    def _nearest(self, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Index and bumper gap of the nearest agent along the last axis of centre `distance` (inf: none)."""
        nearest = distance.argmin(-1)
        centre = np.take_along_axis(distance, nearest[..., None], -1)[..., 0]
        return nearest, centre - self.half - self.half[self.scene, nearest]

    # ------------------------------------------------------------ longitudinal

    def desired_speed(self, s: np.ndarray) -> np.ndarray:
        """Speed factor × the lowest speed limit ahead that the agent can still brake down to."""
        distance = np.maximum(self.route_start - s, 0.0)
        reachable = np.sqrt(self.route_limit**2 + 2.0 * self.d["comfort_decel"] * distance)
        limit = np.where(self.route_end > s, reachable, np.inf).min(0)
        return np.maximum(self.d["speed_factor"] * np.minimum(limit, 40.0), 0.5)

    def obstacles(self, state: _State, s: np.ndarray, speed: np.ndarray) -> tuple[np.ndarray, ...]:
        """(gap to the vehicle ahead, its speed, gap to the nearest place the agent must stop)."""
        leader, lead_gap = self._nearest(np.where(state.ahead > 0, state.ahead, np.inf))
        lead_speed = speed[self.scene, leader]
        stop_gap = np.full(s.shape, np.inf)
        if self.signalised:
            stop_gap = np.minimum(stop_gap, self._red_light_gap(state, s, speed))
        if self.has_conflicts:
            yield_gap, cross_gap, merge_gap, merge_speed = self._right_of_way(state, s, speed)
            stop_gap = np.minimum(stop_gap, np.minimum(yield_gap, cross_gap))
            closer = merge_gap < lead_gap
            lead_gap = np.where(closer, merge_gap, lead_gap)
            lead_speed = np.where(closer, merge_speed, lead_speed)
        return lead_gap, lead_speed, stop_gap

    def _red_light_gap(self, state: _State, s: np.ndarray, speed: np.ndarray) -> np.ndarray:
        light = self.batch.lights[self.scene, self.route_lanes, state.time]  # [M, B, A]
        to_line = self.route_start - (s + self.half)  # front bumper to each route lane's start
        braking = speed**2 / (2.0 * self.d["comfort_decel"])
        stop = (light == TrafficLight.RED) | ((light == TrafficLight.YELLOW) & (to_line > braking))
        return np.where(stop & (to_line > -0.5), to_line - 1.0, np.inf).min(0)

    def _right_of_way(self, state: _State, s: np.ndarray, speed: np.ndarray) -> tuple[np.ndarray, ...]:
        """Stop gaps for yielding, for priority agents facing a committed crosser, and merge following.

        Arrays are [C, B, A]: conflict, scene, agent.
        """
        offset = state.rows[:, 0]
        yield_start = offset.take(self.row_starts + self.yield_lane) - s  # NaN when not on the agent's route
        to_conflict = yield_start + self.s_yield
        to_stop = yield_start + self.stop_s - self.half
        priority_to_conflict = offset.take(self.row_starts + self.priority_lane) + self.s_priority - s
        reach = speed * self.time_gap + 8.0
        coming = (priority_to_conflict > -CLEAR_DISTANCE) & (priority_to_conflict < reach)
        busy = coming.any(2, keepdims=True)
        waiting = to_stop > -0.3
        yield_gap = np.where(waiting & busy, to_stop - 0.5, np.inf).min(0)
        committed = (to_stop <= -0.3) & (to_conflict > -CLEAR_DISTANCE)
        occupied = committed.any(2, keepdims=True)
        front = priority_to_conflict - self.half
        cross_gap = np.where(~self.merge & occupied & (front > 1.0), front - 2.0, np.inf).min(0)
        nearest = np.where(committed, to_conflict, np.inf)
        merger = nearest.argmin(2)  # [C, B] the committed merging agent closest to each merge point
        projected = priority_to_conflict - nearest.min(2, keepdims=True)
        follow = self.merge & occupied & (projected > 0) & (priority_to_conflict > -CLEAR_DISTANCE)
        merger_half = self.half[self.scene_row, merger][..., None]
        merge_gaps = np.where(follow, projected - self.half - merger_half, np.inf)
        pick = merge_gaps.argmin(0)  # [B, A]
        merge_gap = np.take_along_axis(merge_gaps, pick[None], 0)[0]
        merge_speed = speed[self.scene_row, merger][pick, self.scene]
        return yield_gap, cross_gap, merge_gap, merge_speed

    def safe_speed(self, state: _State, s: np.ndarray) -> np.ndarray:
        """A starting speed from which every agent can stop behind whatever is ahead of it."""
        lead_gap, _, stop_gap = self.obstacles(state, s, np.zeros(s.shape))
        gap = np.maximum(np.minimum(lead_gap, stop_gap) - self.d["min_gap"], 0.0)
        return np.sqrt(2.0 * self.d["comfort_decel"] * gap)

    def acceleration(self, state: _State, s: np.ndarray, speed: np.ndarray) -> np.ndarray:
        lead_gap, lead_speed, stop_gap = self.obstacles(state, s, speed)
        return self._idm(speed, self.desired_speed(s), lead_gap, speed - lead_speed, stop_gap)

    def _idm(self, v: np.ndarray, v0: np.ndarray, gap: np.ndarray, dv: np.ndarray, stop_gap: np.ndarray):
        """Intelligent Driver Model against a leader and a standing obstacle (stop line), whichever binds."""
        desired_lead = self.d["min_gap"] + np.maximum(v * self.d["headway"] + v * dv / self.root, 0.0)
        desired_stop = 1.0 + np.maximum(v * self.d["headway"] + v * v / self.root, 0.0)
        lead_ratio = desired_lead / np.maximum(gap, 0.1)
        stop_ratio = desired_stop / np.maximum(stop_gap, 0.1)
        brake = np.maximum(lead_ratio * lead_ratio, stop_ratio * stop_ratio)
        ratio = np.minimum(v / v0, 2.0)
        free = 1.0 - (ratio * ratio) * (ratio * ratio)
        return np.clip(self.d["max_accel"] * (free - brake), -9.0, self.d["max_accel"])

    # ------------------------------------------------------------ lateral

    def lane_change(
        self,
        state: _State,
        s: np.ndarray,
        speed: np.ndarray,
        lateral: np.ndarray,
        target: np.ndarray,
        accel: np.ndarray,
        spontaneous: np.ndarray,
    ) -> np.ndarray:
        """Gap acceptance: change when the target lane is safe and faster (or on a whim), MOBIL-style."""
        b = self.batch
        settled = np.abs(lateral - target) < 0.05
        candidate = settled & b.lane_change[self.scene, state.lane]
        if not candidate.any():
            return target
        best_gain = np.full(s.shape, -np.inf)
        best_shift = state.shift.copy()
        desired = self.desired_speed(s)
        no_stop = np.full(s.shape, np.inf)
        for direction in (1, -1):
            shift = state.shift + direction
            valid = np.abs(shift) <= MAX_SHIFT
            shift = np.clip(shift, -MAX_SHIFT, MAX_SHIFT)
            usable = b.usable_from[self.scene, self.agent, state.route_index, shift + MAX_SHIFT]
            ok = candidate & valid & usable
            if not ok.any():
                continue
            relative = self._stations(self._frame_rows(shift), state.lane, state.fraction) - s[..., None]
            leader, front_gap = self._nearest(np.where(relative > 0, relative, np.inf))
            follower, back_gap = self._nearest(np.where(relative <= 0, -relative, np.inf))
            follower_speed = speed[self.scene, follower]
            closing = np.maximum(follower_speed - speed, 0.0)  # the new follower must not have to brake hard
            safe = (front_gap > 2.0 + 0.3 * speed) & (back_gap > 2.0 + 0.3 * follower_speed + 1.5 * closing)
            new_accel = self._idm(speed, desired, front_gap, speed - speed[self.scene, leader], no_stop)
            gain = np.minimum(new_accel, accel + 2.0) - accel
            wants = (gain > 0.4) | spontaneous
            better = ok & safe & wants & (gain > best_gain)
            best_gain = np.where(better, gain, best_gain)
            best_shift = np.where(better, shift, best_shift)
        changing = best_shift != state.shift
        return np.where(changing, best_shift * b.width[self.scene, state.base_lane], target)


def _plan_positions(batch: _Batch, station: np.ndarray, lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions [B, A, T, 2] and path headings [B, A, T] of the 1-D plan (lane point + offset)."""
    s = np.moveaxis(station, 0, -1)  # [B, A, T]
    num_scenes, num_agents, _ = s.shape
    scene = np.arange(num_scenes)[:, None, None]
    agent = np.arange(num_agents)[None, :, None]
    route_start = np.moveaxis(batch.route_start, 2, 0)[..., None]  # [M, B, A, 1]
    route_index = np.maximum((route_start <= s).sum(0) - 1, 0)
    lane = batch.route_lanes[scene, agent, route_index]
    local = s - batch.route_start[scene, agent, route_index]
    position = np.clip(local / batch.lane_length[scene, lane], 0.0, 1.0) * (LANE_POINTS - 1)
    index = np.minimum(position.astype(int), LANE_POINTS - 2)
    frac = (position - index)[..., None]
    row = (scene * (batch.sentinel + 1) + lane) * LANE_POINTS + index
    centerline = batch.centerline.reshape(-1, 2)
    normals = batch.normal.reshape(-1, 2)
    point = (1 - frac) * centerline.take(row, axis=0) + frac * centerline.take(row + 1, axis=0)
    normal = (1 - frac) * normals.take(row, axis=0) + frac * normals.take(row + 1, axis=0)
    world = point + np.moveaxis(lateral, 0, -1)[..., None] * normal
    return world, np.arctan2(-normal[..., 0], normal[..., 1])


def _track_with_bicycle(
    reference: np.ndarray, speed: np.ndarray, heading: np.ndarray, length: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive kinematic bicycles along `reference` [..., T, 2] with pure pursuit and speed feedback.

    Returns position [..., T, 2], heading [..., T] and speed [..., T]; position t+1 follows from
    the state at t by one forward-Euler step, so velocity = speed · (cos, sin)(heading) is exact.
    Pure pursuit steers onto the arc through the lookahead point, curvature 2 sin(alpha) / distance;
    the steering limit bounds that curvature by tan(MAX_STEER) / wheelbase.
    """
    num_steps = reference.shape[-2]
    lookahead = max(1, round(LOOKAHEAD_S / dt))
    last_step = reference[..., -1:, :] - reference[..., -2:-1, :]
    extension = reference[..., -1:, :] + last_step * np.arange(1, lookahead + 1)[:, None]
    path = np.concatenate([reference, extension], axis=-2)
    path_x, path_y = path[..., 0], path[..., 1]
    max_curvature = np.tan(MAX_STEER) / (0.6 * length)  # wheelbase: 60 % of the vehicle length
    position = np.empty(reference.shape)
    out_heading = np.empty(heading.shape)
    out_speed = np.empty(heading.shape)
    x, y = path_x[..., 0].copy(), path_y[..., 0].copy()
    theta = heading[..., 0].copy()
    for t in range(num_steps):
        cos, sin = np.cos(theta), np.sin(theta)
        along_error = (path_x[..., t] - x) * cos + (path_y[..., t] - y) * sin
        v = np.maximum(speed[..., t] + 0.8 * along_error, 0.0)
        position[..., t, 0], position[..., t, 1], out_heading[..., t], out_speed[..., t] = x, y, theta, v
        to_x, to_y = path_x[..., t + lookahead] - x, path_y[..., t + lookahead] - y
        distance_sq = to_x * to_x + to_y * to_y
        cross = to_y * cos - to_x * sin  # distance · sin(alpha)
        curvature = np.where(distance_sq > 0.25, 2.0 * cross / np.maximum(distance_sq, 1.0), 0.0)
        step = v * dt
        x = x + step * cos
        y = y + step * sin
        theta = theta + step * np.clip(curvature, -max_curvature, max_curvature)
    return position, np.angle(np.exp(1j * out_heading)), out_speed
