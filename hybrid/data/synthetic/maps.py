"""Procedural HD maps: five road families with random lane widths, lengths, angles and curvature.

A `RoadMap` keeps every lane as a centerline of `LANE_POINTS` points evenly spaced in arc length
(the traffic simulator interpolates along these, so the simulated and the published map are the
same), plus the lane graph, the signal plan and the right-of-way conflicts of unsignalised
junctions and merges. `to_scene_map` turns it into the `Lanes` and `DrivableArea` of the Scene.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import ConvexHull

from hybrid.core.validation import ConfigError
from hybrid.data.config import SYNTHETIC_FAMILIES
from hybrid.data.scene import NO_LANE, DrivableArea, Lanes, TrafficLight, TurnDirection

FAMILIES = SYNTHETIC_FAMILIES
LANE_POINTS = 20  # every lane of every synthetic scene is resampled to this many points
MAX_LATERAL_ACCELERATION = 3.0  # m/s², sets the speed limit of curved lanes
YELLOW_S, ALL_RED_S = 3.0, 1.0


@dataclass(frozen=True)
class SignalPlan:
    """Fixed-time signal: phases run in order, each green → yellow → all red.

    `group[l]` is the phase whose green a lane gets (-1: unsignalised). Phases never hold
    conflicting movements (protected left turns), so two conflicting lanes are never green together.
    """

    group: np.ndarray  # [L] int
    green_s: np.ndarray  # [num_phases] seconds
    offset_s: float  # where in the cycle the scene starts

    def states(self, num_steps: int, dt: float) -> np.ndarray:
        """[L, T] int8 TrafficLight per lane and step."""
        phase_length = self.green_s + YELLOW_S + ALL_RED_S
        starts = np.concatenate([[0.0], np.cumsum(phase_length)[:-1]])
        time = (self.offset_s + dt * np.arange(num_steps)) % phase_length.sum()
        phase = np.searchsorted(starts, time, side="right") - 1  # [T]
        into = time - starts[phase]
        state = np.where(
            into < self.green_s[phase],
            TrafficLight.GREEN,
            np.where(into < self.green_s[phase] + YELLOW_S, TrafficLight.YELLOW, TrafficLight.RED),
        )
        lights = np.where(self.group[:, None] == phase[None, :], state[None, :], TrafficLight.RED)
        return np.where(self.group[:, None] >= 0, lights, TrafficLight.NONE).astype(np.int8)


@dataclass(frozen=True)
class Conflicts:
    """Right-of-way rules between two lanes that cross or merge (unsignalised junctions, on-ramps).

    An agent bound for `yield_lane` waits at `stop_s` along it while an agent on `priority_lane`
    is due at the conflict point (`s_priority` along its lane) within `time_gap` seconds.
    """

    yield_lane: np.ndarray  # [C] int
    priority_lane: np.ndarray  # [C] int
    s_yield: np.ndarray  # [C] arc length of the conflict point along the yielding lane
    s_priority: np.ndarray  # [C] arc length of the conflict point along the priority lane
    stop_s: np.ndarray  # [C] where the yielding agent waits along its lane
    merge: np.ndarray  # [C] bool, the lanes join (else they cross)
    time_gap: np.ndarray  # [C] seconds of gap the yielding agent needs

    def __len__(self) -> int:
        return int(self.yield_lane.shape[0])


@dataclass(frozen=True)
class RoadMap:
    """Lanes, their graph and the rules of the road, in the world frame (float64)."""

    family: str
    centerline: np.ndarray  # [L, P, 2], points evenly spaced in arc length
    normal: np.ndarray  # [L, P, 2] unit left normals
    curvature: np.ndarray  # [L, P] signed, 1/m
    length: np.ndarray  # [L] metres
    width: np.ndarray  # [L]
    turn_direction: np.ndarray  # [L] int8
    is_intersection: np.ndarray  # [L] bool
    successors: tuple[tuple[int, ...], ...]
    left_neighbor: np.ndarray  # [L] int, same direction of travel only
    right_neighbor: np.ndarray  # [L] int
    lane_change: np.ndarray  # [L] bool, lane changes allowed from and into this lane
    speed_limit: np.ndarray  # [L] m/s, includes the curvature limit
    signal: SignalPlan | None
    conflicts: Conflicts
    junction_polygons: tuple[np.ndarray, ...]  # drivable areas not covered by a lane (junction boxes)

    def __len__(self) -> int:
        return int(self.centerline.shape[0])


def make_map(family: str, rng: np.random.Generator, horizon_s: float) -> RoadMap:
    """A random map of `family`, long enough that agents can drive for `horizon_s` seconds on it."""
    builders = {
        "straight": _straight_road,
        "curved": _curved_road,
        "intersection": _signalised_intersection,
        "t_junction": _t_junction,
        "merge": _highway_merge,
    }
    if family not in builders:
        raise ConfigError(f"config key 'data.synthetic.families' has unknown family {family!r}; use {FAMILIES}")
    builder = _Builder(family)
    builders[family](builder, rng, horizon_s)
    road = builder.build(rotation=rng.uniform(-np.pi, np.pi), origin=rng.uniform(-200.0, 200.0, 2))
    if builder.priority_rank:
        road = replace(road, conflicts=_priority_conflicts(road, builder.priority_rank, rng.uniform(2.5, 4.0)))
    return road


def to_scene_map(road: RoadMap, num_steps: int, dt: float) -> tuple[Lanes, DrivableArea]:
    """Boundaries at ±width/2 along the normals, one drivable polygon per lane plus the junction boxes."""
    half_width = 0.5 * road.width[:, None, None] * road.normal
    lefts, rights = road.centerline + half_width, road.centerline - half_width
    num_lanes = len(road)
    predecessors: list[list[int]] = [[] for _ in range(num_lanes)]
    for lane, successors in enumerate(road.successors):
        for successor in successors:
            predecessors[successor].append(lane)
    lights = road.signal.states(num_steps, dt) if road.signal is not None else np.zeros((num_lanes, num_steps), np.int8)
    lanes = Lanes(
        centerline=road.centerline.astype(np.float32),
        left_boundary=lefts.astype(np.float32),
        right_boundary=rights.astype(np.float32),
        turn_direction=road.turn_direction.astype(np.int8),
        is_intersection=road.is_intersection.copy(),
        traffic_light=lights,
        predecessors=_pad_links(predecessors),
        successors=_pad_links([list(s) for s in road.successors]),
        left_neighbor=road.left_neighbor.astype(np.int32),
        right_neighbor=road.right_neighbor.astype(np.int32),
    )
    polygons = list(np.concatenate([lefts, rights[:, ::-1]], axis=1))
    polygons.extend(road.junction_polygons)
    return lanes, DrivableArea.from_polygons(polygons)


def conflicting_pairs(centerlines: np.ndarray, successors: np.ndarray, candidates: np.ndarray) -> list[tuple]:
    """Pairs of `candidates` lanes whose centerlines [L, P, 2] cross or that share a successor.

    Returns (lane_i, lane_j, s_i, s_j, merge) with the arc lengths of the conflict point (the lane
    ends for a merge, the first crossing otherwise). Lanes that only share their start point (they
    diverge from one lane) do not conflict.
    """
    candidates = np.asarray(candidates, int)
    lines = centerlines[candidates]  # [K, P, 2]
    arc = np.concatenate([np.zeros((len(lines), 1)), np.cumsum(np.linalg.norm(np.diff(lines, axis=1), axis=-1), 1)], 1)
    p, r = lines[:, None, :-1, None], np.diff(lines, axis=1)[:, None, :, None]  # [K, 1, S, 1, 2]
    q, d = lines[None, :, None, :-1], np.diff(lines, axis=1)[None, :, None, :]  # [1, K, 1, S, 2]
    denom = r[..., 0] * d[..., 1] - r[..., 1] * d[..., 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[..., 0] * d[..., 1] - qp[..., 1] * d[..., 0]) / denom
        u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / denom
    hit = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)  # [K, K, S, S]
    shared_start = np.linalg.norm(lines[:, None, 0] - lines[None, :, 0], axis=-1) < 0.5
    hit[..., 0, 0] &= ~shared_start  # diverging lanes touch at their common start
    result = []
    for a in range(len(candidates)):
        for b in range(a + 1, len(candidates)):
            i, j = int(candidates[a]), int(candidates[b])
            if set(successors[i][successors[i] >= 0]) & set(successors[j][successors[j] >= 0]):
                result.append((i, j, float(arc[a, -1]), float(arc[b, -1]), True))
            elif hit[a, b].any():
                k, m = np.argwhere(hit[a, b])[0]
                s_i = arc[a, k] + t[a, b, k, m] * (arc[a, k + 1] - arc[a, k])
                s_j = arc[b, m] + u[a, b, k, m] * (arc[b, m + 1] - arc[b, m])
                result.append((i, j, float(s_i), float(s_j), False))
    return result


# ---------------------------------------------------------------- families


def _straight_road(builder: _Builder, rng: np.random.Generator, horizon_s: float) -> None:
    speed = rng.uniform(12.0, 28.0)
    length = max(rng.uniform(160.0, 260.0), 1.3 * speed * horizon_s + 60.0)
    reference = _integrate_curve(np.zeros(2), 0.0, [(length, 0.0)])
    _road(builder, rng, reference, speed, num_forward=int(rng.integers(2, 5)), num_backward=int(rng.integers(0, 3)))


def _curved_road(builder: _Builder, rng: np.random.Generator, horizon_s: float) -> None:
    speed = rng.uniform(10.0, 22.0)
    length = max(rng.uniform(160.0, 240.0), 1.3 * speed * horizon_s + 60.0)
    num_pieces = int(rng.integers(2, 5))
    piece_lengths = rng.dirichlet(np.full(num_pieces, 3.0)) * length
    radii = rng.uniform(30.0, 120.0, num_pieces)
    signs = rng.choice([-1.0, 1.0], num_pieces)
    pieces = [(float(p), float(s / r)) for p, s, r in zip(piece_lengths, signs, radii, strict=True)]
    reference = _integrate_curve(np.zeros(2), 0.0, pieces)
    _road(builder, rng, reference, speed, num_forward=int(rng.integers(2, 4)), num_backward=int(rng.integers(0, 3)))


def _road(
    builder: _Builder,
    rng: np.random.Generator,
    reference: np.ndarray,
    speed: float,
    num_forward: int,
    num_backward: int,
) -> None:
    """A carriageway along `reference`: forward lanes right of it, backward lanes left, split in segments."""
    width = rng.uniform(3.0, 3.8)
    num_segments = int(rng.integers(3, 6))
    cuts = _cut_indices(len(reference), num_segments, rng)
    _parallel_lanes(builder, reference, cuts, width, num_forward, speed, lane_change=True)
    backward_cuts = (len(reference) - 1 - cuts)[::-1]
    _parallel_lanes(builder, reference[::-1], backward_cuts, width, num_backward, speed, lane_change=True)


def _parallel_lanes(
    builder: _Builder,
    reference: np.ndarray,
    cuts: np.ndarray,
    width: float,
    count: int,
    speed: float,
    lane_change: bool,
) -> list[list[int]]:
    """`count` lanes right of `reference` (lane 0 innermost), each cut at `cuts` into linked segments."""
    lanes: list[list[int]] = []
    for k in range(count):
        line = _offset(reference, -(k + 0.5) * width)
        segments = [
            builder.lane(line[a : b + 1], width, speed=speed, lane_change=lane_change)
            for a, b in itertools.pairwise(cuts)
        ]
        for a, b in itertools.pairwise(segments):
            builder.link(a, b)
        lanes.append(segments)
    for k in range(count - 1):
        for left, right in zip(lanes[k], lanes[k + 1], strict=True):
            builder.neighbors(left, right)
    return lanes


def _signalised_intersection(builder: _Builder, rng: np.random.Generator, horizon_s: float) -> None:
    angles = np.arange(4) * np.pi / 2 + rng.uniform(-0.2, 0.2, 4)
    speed = rng.uniform(10.0, 15.0)
    lanes_per_arm = int(rng.integers(1, 3))
    arms = _junction(builder, rng, angles, lanes_per_arm, speed, horizon_s)
    # phases: arms 0/2 straight+right, arms 0/2 left, arms 1/3 straight+right, arms 1/3 left
    group = np.full(builder.count, -1)
    for lane, (arm, turn) in arms.connector_movement.items():
        group[lane] = 2 * (arm % 2) + (1 if turn == TurnDirection.LEFT else 0)
    green = np.array([rng.uniform(8.0, 16.0), rng.uniform(4.0, 7.0), rng.uniform(8.0, 16.0), rng.uniform(4.0, 7.0)])
    cycle = float((green + YELLOW_S + ALL_RED_S).sum())
    builder.signal = SignalPlan(group=group, green_s=green, offset_s=float(rng.uniform(0.0, cycle)))


def _t_junction(builder: _Builder, rng: np.random.Generator, horizon_s: float) -> None:
    """Main road east-west with priority, a stem from the south that yields; main left turns yield too."""
    angles = np.array([0.0, np.pi, -np.pi / 2]) + rng.uniform(-0.15, 0.15, 3)
    speed = rng.uniform(10.0, 15.0)
    arms = _junction(builder, rng, angles, 1, speed, horizon_s)
    for lane, (arm, turn) in arms.connector_movement.items():
        straight, right, left = TurnDirection.STRAIGHT, TurnDirection.RIGHT, TurnDirection.LEFT
        builder.priority_rank[lane] = 3 if arm == 2 else {straight: 0, right: 1, left: 2}[turn]


def _priority_conflicts(road: RoadMap, rank: dict[int, int], time_gap: float) -> Conflicts:
    """Conflicts between connectors: the one with the higher rank yields, waiting at its start."""
    successors = _pad_links([list(s) for s in road.successors])
    rules = []
    for i, j, s_i, s_j, merge in conflicting_pairs(road.centerline, successors, np.array(sorted(rank))):
        if rank[i] == rank[j]:
            continue
        (y, s_y), (p, s_p) = ((i, s_i), (j, s_j)) if rank[i] > rank[j] else ((j, s_j), (i, s_i))
        rules.append((y, p, s_y, s_p, 0.0, merge, time_gap))
    return _conflicts(rules)


def _highway_merge(builder: _Builder, rng: np.random.Generator, horizon_s: float) -> None:
    """Main carriageway, an on-ramp that becomes an acceleration lane and tapers into the right lane,
    and downstream an off-ramp that diverges from the right lane (a branch: drivers exit or stay)."""
    speed = rng.uniform(22.0, 30.0)
    width = rng.uniform(3.4, 3.8)
    upstream = max(rng.uniform(80.0, 140.0), 0.6 * speed * horizon_s)
    accel_length = rng.uniform(60.0, 110.0)
    taper_length = rng.uniform(30.0, 45.0)
    to_diverge = rng.uniform(25.0, 60.0)
    downstream = max(rng.uniform(80.0, 140.0), 0.8 * speed * horizon_s)
    curvature = rng.uniform(-1.0, 1.0) / 600.0
    total = upstream + accel_length + taper_length + to_diverge + downstream
    reference = _integrate_curve(np.zeros(2), 0.0, [(total, curvature)])
    spacing = _arc_length(reference)[-1] / (len(reference) - 1)
    marks = np.cumsum([0.0, upstream, accel_length, taper_length, to_diverge, downstream])
    index = np.minimum(np.round(marks / spacing).astype(int), len(reference) - 1)
    cuts = index[[0, 1, 3, 4, 5]]
    num_main = int(rng.integers(2, 4))
    main = _parallel_lanes(builder, reference, cuts, width, num_main, speed, lane_change=True)
    right_merge = main[-1][1]
    outer = _offset(reference, -(num_main + 0.5) * width)
    accel_line = outer[index[1] : index[2] + 1]
    accel = builder.lane(accel_line, width, speed=speed, lane_change=False)
    builder.neighbors(right_merge, accel)
    taper_end = builder.centerlines[main[-1][2]][0]
    taper = builder.lane(
        _bezier(accel_line[-1], _end_heading(accel_line), taper_end, _start_heading(builder.centerlines[main[-1][2]])),
        width,
        speed=speed,
        lane_change=False,
    )
    builder.link(accel, taper)
    builder.link(taper, main[-1][2])
    ramp_angle = rng.uniform(0.2, 0.45)
    ramp_length = rng.uniform(60.0, 100.0)
    heading = _start_heading(accel_line)
    ramp_start = accel_line[0] - ramp_length * np.array([np.cos(heading + ramp_angle), np.sin(heading + ramp_angle)])
    ramp = builder.lane(
        _bezier(ramp_start, heading + ramp_angle, accel_line[0], heading),
        width,
        speed=rng.uniform(15.0, 20.0),
        lane_change=False,
    )
    builder.link(ramp, accel)
    builder.merges.append((taper, right_merge, rng.uniform(1.2, 2.2)))
    diverge_from = builder.centerlines[main[-1][3]]
    exit_heading = _start_heading(diverge_from) - rng.uniform(0.2, 0.4)
    exit_length = rng.uniform(60.0, 100.0)
    exit_end = diverge_from[0] + exit_length * np.array([np.cos(exit_heading), np.sin(exit_heading)])
    exit_ramp = builder.lane(
        _bezier(diverge_from[0], _start_heading(diverge_from), exit_end, exit_heading),
        width,
        speed=rng.uniform(15.0, 20.0),
        lane_change=False,
    )
    builder.link(main[-1][2], exit_ramp)


@dataclass
class _JunctionLanes:
    connector_movement: dict[int, tuple[int, int]]  # connector lane → (arm it comes from, TurnDirection)


def _junction(
    builder: _Builder,
    rng: np.random.Generator,
    angles: np.ndarray,
    lanes_per_arm: int,
    speed: float,
    horizon_s: float,
) -> _JunctionLanes:
    """Straight arms at `angles` (counter-clockwise, pointing away from the centre) joined by connectors."""
    width = rng.uniform(3.0, 3.7)
    sorted_angles = np.sort(np.mod(angles, 2 * np.pi))
    gaps = np.diff(np.concatenate([sorted_angles, sorted_angles[:1] + 2 * np.pi]))
    narrowest = min(float(gaps.min()), np.pi / 2)
    radius = lanes_per_arm * width / np.tan(narrowest / 2) + rng.uniform(2.0, 4.0)
    inbound, outbound = [], []
    for angle in angles:
        out_dir = np.array([np.cos(angle), np.sin(angle)])
        normal = np.array([-out_dir[1], out_dir[0]])
        length = max(rng.uniform(55.0, 85.0), 0.75 * speed * horizon_s + 20.0)
        arm_in, arm_out = [], []
        for i in range(lanes_per_arm):
            side = (i + 0.5) * width * normal
            far, near = (radius + length) * out_dir, radius * out_dir
            arm_in.append(builder.lane(_line(far + side, near + side), width, speed=speed, lane_change=True))
            arm_out.append(builder.lane(_line(near - side, far - side), width, speed=speed, lane_change=True))
        for i in range(lanes_per_arm - 1):
            builder.neighbors(arm_in[i], arm_in[i + 1])
            builder.neighbors(arm_out[i], arm_out[i + 1])
        inbound.append(arm_in)
        outbound.append(arm_out)
    last = lanes_per_arm - 1
    links = []  # (arm, turn, inbound lane, outbound lane) of every connector
    for a, angle_a in enumerate(angles):
        for b, angle_b in enumerate(angles):
            if a == b:
                continue
            turn_angle = np.angle(np.exp(1j * (angle_b - angle_a - np.pi)))
            if abs(turn_angle) < np.pi / 4:
                turn, pairs = TurnDirection.STRAIGHT, [(i, i) for i in range(lanes_per_arm)]
            elif turn_angle > 0:
                turn, pairs = TurnDirection.LEFT, [(0, 0)]
            else:
                turn, pairs = TurnDirection.RIGHT, [(last, last)]
            links.extend((a, int(turn), inbound[a][i], outbound[b][j]) for i, j in pairs)
    starts = np.array([builder.centerlines[link[2]][-2:] for link in links])  # [K, 2, 2]
    ends = np.array([builder.centerlines[link[3]][:2] for link in links])
    start_heading = np.arctan2(*(starts[:, 1] - starts[:, 0]).T[::-1])
    end_heading = np.arctan2(*(ends[:, 1] - ends[:, 0]).T[::-1])
    curves = _bezier(starts[:, 1], start_heading, ends[:, 0], end_heading)
    movements: dict[int, tuple[int, int]] = {}
    for (arm, turn, start_lane, end_lane), curve in zip(links, curves, strict=True):
        connector = builder.lane(curve, width, speed=speed, turn=turn, intersection=True)
        builder.link(start_lane, connector)
        builder.link(connector, end_lane)
        movements[connector] = (arm, turn)
    mouths = []  # boundary points where the arms meet the junction box
    for arm_in, arm_out in zip(inbound, outbound, strict=True):
        ends = [builder.centerlines[lane][-2:] for lane in arm_in] + [
            builder.centerlines[lane][1::-1] for lane in arm_out
        ]
        for before, point in ends:
            tangent = (point - before) / np.linalg.norm(point - before)
            normal = 0.5 * width * np.array([-tangent[1], tangent[0]])
            mouths.extend([point + normal, point - normal])
    mouths = np.array(mouths)
    builder.junction_polygons.append(mouths[ConvexHull(mouths).vertices])
    return _JunctionLanes(connector_movement=movements)


# ---------------------------------------------------------------- builder and curve helpers


class _Builder:
    """Collects lanes and links in a local frame; `build` resamples every lane at once and places the map."""

    def __init__(self, family: str) -> None:
        self.family = family
        self.centerlines: list[np.ndarray] = []  # raw polylines, any spacing
        self.widths: list[float] = []
        self.turns: list[int] = []
        self.intersection: list[bool] = []
        self.lane_changes: list[bool] = []
        self.speeds: list[float] = []
        self.successors: list[list[int]] = []
        self.left: dict[int, int] = {}
        self.right: dict[int, int] = {}
        self.signal: SignalPlan | None = None
        self.merges: list[tuple[int, int, float]] = []  # (yielding lane, priority lane, time gap)
        self.priority_rank: dict[int, int] = {}  # connector → rank at an unsignalised junction
        self.junction_polygons: list[np.ndarray] = []

    @property
    def count(self) -> int:
        return len(self.centerlines)

    def lane(
        self,
        points: np.ndarray,
        width: float,
        *,
        speed: float,
        turn: int = TurnDirection.STRAIGHT,
        intersection: bool = False,
        lane_change: bool = False,
    ) -> int:
        self.centerlines.append(np.asarray(points, np.float64))
        self.widths.append(float(width))
        self.turns.append(int(turn))
        self.intersection.append(intersection)
        self.lane_changes.append(lane_change)
        self.speeds.append(float(speed))
        self.successors.append([])
        return self.count - 1

    def link(self, lane: int, successor: int) -> None:
        self.successors[lane].append(successor)

    def neighbors(self, left: int, right: int) -> None:
        self.right[left] = right
        self.left[right] = left

    def build(self, rotation: float, origin: np.ndarray) -> RoadMap:
        c, s = np.cos(rotation), np.sin(rotation)
        rotate = np.array([[c, -s], [s, c]])
        centerline = _resample_all(self.centerlines, LANE_POINTS) @ rotate.T + origin
        tangent = np.gradient(centerline, axis=1)
        tangent /= np.sqrt((tangent**2).sum(-1, keepdims=True))
        normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
        step = np.diff(centerline, axis=1)
        length = np.sqrt((step**2).sum(-1)).sum(1)
        heading = np.unwrap(np.arctan2(tangent[..., 1], tangent[..., 0]), axis=1)
        curvature = np.gradient(heading, axis=1) / (length / (LANE_POINTS - 1))[:, None]
        speed = np.minimum(self.speeds, np.sqrt(MAX_LATERAL_ACCELERATION / np.maximum(np.abs(curvature).max(1), 1e-6)))
        rules = [(y, p, length[y], length[p], 0.0, True, gap) for y, p, gap in self.merges]
        count = self.count
        return RoadMap(
            family=self.family,
            centerline=centerline,
            normal=normal,
            curvature=curvature,
            length=length,
            width=np.array(self.widths),
            turn_direction=np.array(self.turns, np.int8),
            is_intersection=np.array(self.intersection, bool),
            successors=tuple(tuple(s) for s in self.successors),
            left_neighbor=np.array([self.left.get(i, NO_LANE) for i in range(count)], int),
            right_neighbor=np.array([self.right.get(i, NO_LANE) for i in range(count)], int),
            lane_change=np.array(self.lane_changes, bool),
            speed_limit=speed,
            signal=self.signal,
            conflicts=_conflicts(rules),
            junction_polygons=tuple(p @ rotate.T + origin for p in self.junction_polygons),
        )


def _conflicts(rules: list[tuple]) -> Conflicts:
    columns = list(zip(*rules, strict=True)) if rules else [()] * 7
    return Conflicts(
        yield_lane=np.array(columns[0], int),
        priority_lane=np.array(columns[1], int),
        s_yield=np.array(columns[2], float),
        s_priority=np.array(columns[3], float),
        stop_s=np.array(columns[4], float),
        merge=np.array(columns[5], bool),
        time_gap=np.array(columns[6], float),
    )


def _resample_all(polylines: list[np.ndarray], count: int) -> np.ndarray:
    """[L, count, 2]: every polyline resampled evenly in arc length with one `np.interp` call."""
    longest = max(len(p) for p in polylines)
    padded = np.empty((len(polylines), longest, 2))
    for i, p in enumerate(polylines):
        padded[i, : len(p)] = p
        padded[i, len(p) :] = p[-1]
    s = np.concatenate(
        [np.zeros((len(polylines), 1)), np.cumsum(np.sqrt((np.diff(padded, axis=1) ** 2).sum(-1)), axis=1)], axis=1
    )
    # lay the lanes end to end on one axis, far apart, so one interpolation serves them all
    shift = (s[:, -1].max() + 1.0) * np.arange(len(polylines))[:, None]
    target = np.linspace(0.0, 1.0, count)[None, :] * s[:, -1:] + shift
    xp = (s + shift).ravel()
    x = np.interp(target.ravel(), xp, padded[..., 0].ravel())
    y = np.interp(target.ravel(), xp, padded[..., 1].ravel())
    return np.stack([x, y], axis=-1).reshape(len(polylines), count, 2)


def _arc_length(points: np.ndarray) -> np.ndarray:
    step = points[1:] - points[:-1]
    return np.concatenate([[0.0], np.cumsum(np.sqrt((step**2).sum(axis=1)))])


def _resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """Uniform arc-length resampling with about `spacing` metres between points (fits the length exactly)."""
    s = _arc_length(points)
    count = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    target = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(target, s, points[:, 0]), np.interp(target, s, points[:, 1])], axis=1)


def _start_heading(points: np.ndarray) -> float:
    d = points[1] - points[0]
    return float(np.arctan2(d[1], d[0]))


def _end_heading(points: np.ndarray) -> float:
    d = points[-1] - points[-2]
    return float(np.arctan2(d[1], d[0]))


def _offset(points: np.ndarray, distance: float) -> np.ndarray:
    """The parallel curve `distance` to the left (negative: right)."""
    tangent = np.gradient(points, axis=0)
    tangent /= np.sqrt((tangent**2).sum(axis=1, keepdims=True))
    return points + distance * np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)


def _line(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    return np.stack([start, end])


def _integrate_curve(start: np.ndarray, heading: float, pieces: list[tuple[float, float]]) -> np.ndarray:
    """A curve of piecewise-constant curvature: `pieces` are (length, curvature) in order."""
    step = 0.25
    curvature = np.concatenate([np.full(max(1, round(length / step)), k) for length, k in pieces])
    headings = heading + np.concatenate([[0.0], np.cumsum(curvature * step)])
    mid = 0.5 * (headings[1:] + headings[:-1])
    steps = step * np.stack([np.cos(mid), np.sin(mid)], axis=1)
    return _resample(start + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)]), spacing=0.5)


_BEZIER_T = np.linspace(0.0, 1.0, 64)[:, None]
_BERNSTEIN = np.concatenate(
    [(1 - _BEZIER_T) ** 3, 3 * (1 - _BEZIER_T) ** 2 * _BEZIER_T, 3 * (1 - _BEZIER_T) * _BEZIER_T**2, _BEZIER_T**3],
    axis=1,
)  # [64, 4]


def _bezier(start: np.ndarray, start_heading, end: np.ndarray, end_heading) -> np.ndarray:
    """Cubic Bézier curves [..., 64, 2] between poses [..., 2], control points 0.4 chord along the headings."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    reach = 0.4 * np.sqrt(((end - start) ** 2).sum(-1, keepdims=True))
    p1 = start + reach * np.stack([np.cos(start_heading), np.sin(start_heading)], axis=-1)
    p2 = end - reach * np.stack([np.cos(end_heading), np.sin(end_heading)], axis=-1)
    controls = np.stack([start, p1, p2, end], axis=-2)  # [..., 4, 2]
    return _BERNSTEIN @ controls


def _cut_indices(num_points: int, num_segments: int, rng: np.random.Generator) -> np.ndarray:
    """Segment boundaries (indices into a polyline), roughly even with jitter."""
    fractions = np.cumsum(rng.uniform(0.7, 1.3, num_segments))
    fractions = np.concatenate([[0.0], fractions / fractions[-1]])
    return np.unique(np.round(fractions * (num_points - 1)).astype(int))


def _pad_links(links: list[list[int]]) -> np.ndarray:
    width = max(1, max((len(x) for x in links), default=1))
    out = np.full((len(links), width), NO_LANE, np.int32)
    for i, row in enumerate(links):
        out[i, : len(row)] = row
    return out
