"""Non-learned predictors: the floor every learned row of a table has to beat.

- `ConstantVelocityPredictor`: K speed profiles along the last observed velocity.
- `LaneFollowingPredictor`: the same speed profiles along the lane centerlines ahead of each agent.
- `SplinePredictor`: a cubic spline in time through the current position and a set of key
  positions (the DL stage's output, or any other), i.e. the RL stage without the RL.
All three return uniform or given probabilities and implement the `Predictor` protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.interpolate import CubicSpline

from hybrid.core.geometry import wrap_angle
from hybrid.core.prediction import KeyPositions, Prediction, rows_by_scene
from hybrid.data.geometry import project_to_polylines
from hybrid.data.scene import NO_LANE, Scene, prediction_targets
from hybrid.data.state import MIN_DIRECTION_SPEED, VELOCITY_WINDOW, AgentStates, agent_states


class Predictor(Protocol):
    """Anything that predicts K futures for the agents of a list of scenes."""

    name: str

    def predict(self, scenes: list[Scene]) -> Prediction: ...


def current_states(scenes: list[Scene], velocity_window: int = VELOCITY_WINDOW) -> AgentStates:
    """The states of every prediction target (`prediction_targets`) of the scenes."""
    targets = [prediction_targets(scene) for scene in scenes]
    scene_index = np.concatenate([np.full(len(t), s, np.int64) for s, t in enumerate(targets)])
    agent_index = np.concatenate(targets).astype(np.int64)
    return agent_states(scenes, scene_index, agent_index, velocity_window)


def travelled_distance(
    speed: np.ndarray, speed_factors: tuple[float, ...], accelerations: tuple[float, ...], time: np.ndarray
) -> np.ndarray:
    """Distance `[N, K, F]` covered by each speed profile from current speeds `[N]` at times `[F]`.

    Profile k starts at `speed_factors[k]` times the current speed and changes speed at
    `accelerations[k]` m/s^2; a braking profile stops at zero speed rather than reversing.
    """
    factor = np.asarray(speed_factors, np.float64)[None, :, None]  # [1, K, 1]
    acceleration = np.asarray(accelerations, np.float64)[None, :, None]
    initial_speed = factor * speed[:, None, None]  # [N, K, 1]
    stop_time = np.where(acceleration < 0, initial_speed / np.maximum(-acceleration, 1e-9), np.inf)
    moving_time = np.minimum(time[None, None, :], stop_time)
    return initial_speed * moving_time + 0.5 * acceleration * moving_time**2


def speed_profile_trajectories(
    states: AgentStates, speed_factors: tuple[float, ...], accelerations: tuple[float, ...]
) -> np.ndarray:
    """One straight-line trajectory per profile `[N, K, F, 2]` along each agent's direction of motion."""
    time = np.arange(1, states.num_future + 1) * states.dt
    travelled = travelled_distance(states.speed, speed_factors, accelerations, time)
    return states.position[:, None, None, :] + travelled[..., None] * states.direction[:, None, None, :]


class ConstantVelocityPredictor:
    """K speed profiles along the last observed velocity, with uniform probabilities.

    The defaults, most different from constant speed first (braking to a stop is the commonest
    departure from it), are: constant speed, a moderate braking, a moderate speeding-up, and
    constant speeds 0.75, 1.3 and 0.5 times the current one; the first `num_modes` are used.
    Probabilities are uniform: nothing observed makes one profile more likely than another.
    """

    name = "constant_velocity"

    def __init__(
        self,
        num_modes: int = 6,
        speed_factors: tuple[float, ...] = (1.0, 1.0, 1.0, 0.75, 1.3, 0.5),
        accelerations: tuple[float, ...] = (0.0, -3.0, 2.0, 0.0, 0.0, 0.0),
        velocity_window: int = VELOCITY_WINDOW,
    ) -> None:
        if len(speed_factors) != len(accelerations):
            raise ValueError(f"{len(speed_factors)} speed_factors but {len(accelerations)} accelerations")
        if not 1 <= num_modes <= len(speed_factors):
            raise ValueError(f"num_modes = {num_modes} must lie in [1, {len(speed_factors)}], one per profile")
        self.num_modes = num_modes
        self.speed_factors = tuple(speed_factors[:num_modes])
        self.accelerations = tuple(accelerations[:num_modes])
        self.velocity_window = velocity_window

    def predict(self, scenes: list[Scene]) -> Prediction:
        states = current_states(scenes, self.velocity_window)
        trajectories = speed_profile_trajectories(states, self.speed_factors, self.accelerations)
        return _uniform_prediction(trajectories, states)


class LaneFollowingPredictor:
    """The constant-velocity speed profiles, driven along the lane centerlines ahead of each agent.

    Candidate lanes are those whose centerline passes within `search_radius` of the agent and
    whose heading there is within `max_heading_error` of the agent's direction of motion, closest
    first. From each, successor lanes are expanded (every branch) until a path is long enough for
    the horizon; a path that dead-ends is extrapolated straight. With m paths (at most
    `num_modes`), mode k drives path k mod m at speed profile k div m, so every path gets the
    constant speed first and the other profiles as modes allow. A moving agent starts at its
    lateral offset from the centerline and closes it linearly by the end of the horizon, so the
    path of a neighbouring lane becomes a lane change; a standing agent keeps its offset. Agents
    without a map or a matching lane get the constant-velocity prediction. Probabilities are
    uniform: distance and heading error say which lane the agent is on, not which branch it takes.
    """

    name = "lane_following"

    def __init__(
        self,
        num_modes: int = 6,
        search_radius: float = 3.0,
        max_heading_error: float = np.pi / 4,
        velocity_window: int = VELOCITY_WINDOW,
    ) -> None:
        self.num_modes = num_modes
        self.search_radius = search_radius
        self.max_heading_error = max_heading_error
        self.fallback = ConstantVelocityPredictor(num_modes=num_modes, velocity_window=velocity_window)

    def predict(self, scenes: list[Scene]) -> Prediction:
        states = current_states(scenes, self.fallback.velocity_window)
        profiles = (self.fallback.speed_factors, self.fallback.accelerations)
        trajectories = speed_profile_trajectories(states, *profiles)
        time = np.arange(1, states.num_future + 1) * states.dt  # [F]
        travelled = travelled_distance(states.speed, *profiles, time)  # [N, K, F]
        modes = np.arange(self.num_modes)
        for scene, rows in zip(scenes, rows_by_scene(states.scene_index, len(scenes)), strict=True):
            if len(scene.lanes) == 0 or rows.size == 0:
                continue
            paths = self._lane_paths(scene, states, rows, needed_length=travelled[rows, :, -1].max(axis=1))
            num_paths = np.bincount(paths.row, minlength=rows.size)
            on_lane = np.flatnonzero(num_paths > 0)
            if on_lane.size == 0:
                continue
            first_path = np.cumsum(num_paths) - num_paths  # paths are grouped by row, in row order
            path = first_path[on_lane, None] + modes % num_paths[on_lane, None]  # [M, K]
            profile = modes // num_paths[on_lane, None]
            agent_rows = rows[on_lane, None]
            arc_length = paths.start_arc_length[path, None] + travelled[agent_rows, profile]  # [M, K, F]
            points, tangents = _along_polylines(
                paths.points[path.ravel()], paths.num_points[path.ravel()], arc_length.reshape(-1, time.size)
            )
            moving = states.speed[agent_rows][..., None] >= MIN_DIRECTION_SPEED  # [M, 1, 1]
            offset_left = np.where(moving, 1.0 - time / time[-1], 1.0) * paths.lateral_offset[path, None]
            normals = np.stack([-tangents[..., 1], tangents[..., 0]], axis=-1).reshape(*arc_length.shape, 2)
            trajectories[rows[on_lane]] = points.reshape(*arc_length.shape, 2) + offset_left[..., None] * normals
        return _uniform_prediction(trajectories, states)

    def _lane_paths(self, scene: Scene, states: AgentStates, rows: np.ndarray, needed_length: np.ndarray) -> _Paths:
        """Up to `num_modes` lane paths for each agent `rows` of one scene."""
        lanes = scene.lanes
        centerlines = lanes.centerline.astype(np.float64)
        distance, projected, lane_heading = project_to_polylines(states.position[rows], centerlines)  # [N, L]
        motion_heading = np.arctan2(states.direction[rows, 1], states.direction[rows, 0])
        heading_error = np.abs(wrap_angle(lane_heading - motion_heading[:, None]))
        matches = (distance <= self.search_radius) & (heading_error <= self.max_heading_error)
        segment_length = np.linalg.norm(np.diff(centerlines, axis=1), axis=-1)  # [L, P - 1]
        lane_length = segment_length.sum(axis=1)

        path_row, sequences, start_arc_length, lateral_offset = [], [], [], []
        for i in np.flatnonzero(matches.any(axis=1)):
            candidates = np.flatnonzero(matches[i])
            candidates = candidates[np.argsort(distance[i, candidates], kind="stable")]
            arcs = _arc_length_on(centerlines[candidates], segment_length[candidates], projected[i, candidates])
            agent_sequences: list[list[int]] = []
            used_starts: list[int] = []
            for lane, arc in zip(candidates, arcs, strict=True):
                if any(lane in s for s in agent_sequences) or np.isin(lanes.successors[lane], used_starts).any():
                    continue  # the road of a closer candidate, seen from the other side of a lane joint
                used_starts.append(int(lane))
                beyond_lane = needed_length[i] - (lane_length[lane] - arc)
                new = _successor_sequences(
                    lanes.successors,
                    lane_length,
                    int(lane),
                    beyond_lane,
                    self.num_modes - len(agent_sequences),
                )
                left_normal = np.array([-np.sin(lane_heading[i, lane]), np.cos(lane_heading[i, lane])])
                offset = float((states.position[rows[i]] - projected[i, lane]) @ left_normal)
                for sequence in new:
                    path_row.append(i)
                    agent_sequences.append(sequence)
                    sequences.append(sequence)
                    start_arc_length.append(arc)
                    lateral_offset.append(offset)
                if len(agent_sequences) == self.num_modes:
                    break
        points, num_points = _concatenate_lanes(centerlines, sequences)
        return _Paths(
            row=np.asarray(path_row, np.int64),
            points=points,
            num_points=num_points,
            start_arc_length=np.asarray(start_arc_length),
            lateral_offset=np.asarray(lateral_offset),
        )


def spline_through_key_positions(
    current_position: np.ndarray,
    current_velocity: np.ndarray,
    key_positions: np.ndarray,
    key_steps: np.ndarray,
    num_future: int,
    dt: float,
) -> np.ndarray:
    """A cubic spline in time through the current position and K modes of key positions.

    Shapes: `[N, 2]`, `[N, 2]` (m/s), `[N, K, n_key, 2]`, `[n_key]` (1-based future steps) ->
    `[N, K, num_future, 2]`. The spline starts with the current velocity (clamped start), has zero
    acceleration at the last key (natural end), and passes exactly through each key position at
    its step; past the last key step it continues straight at the spline's final velocity.
    All N * K * 2 coordinates share the knots, so one spline fit covers them all.
    """
    n, k, n_key, _ = key_positions.shape
    steps = np.asarray(key_steps, np.float64)
    if steps.shape != (n_key,) or steps[0] < 1 or (np.diff(steps) <= 0).any():
        raise ValueError(f"key_steps {key_steps} must be {n_key} strictly increasing future steps >= 1")
    if n * k == 0:
        return np.zeros((n, k, num_future, 2))
    knots = np.concatenate([[0.0], steps]) * dt
    start = np.broadcast_to(current_position[:, None, None, :], (n, k, 1, 2))
    values = np.moveaxis(np.concatenate([start, key_positions], axis=2), 2, 0).reshape(n_key + 1, -1)
    start_velocity = np.broadcast_to(current_velocity[:, None, :], (n, k, 2)).reshape(-1)
    spline = CubicSpline(knots, values, axis=0, bc_type=((1, start_velocity), (2, np.zeros_like(start_velocity))))
    time = np.arange(1, num_future + 1) * dt
    within = np.minimum(time, knots[-1])
    positions = spline(within) + (time - within)[:, None] * spline(knots[-1], 1)[None, :]  # [F, N * K * 2]
    return positions.reshape(num_future, n, k, 2).transpose(1, 2, 0, 3)


class SplinePredictor:
    """Key positions joined by `spline_through_key_positions`: the non-learned RL-stage reference.

    Given the DL stage's key positions this is the "DL key positions + spline" row; the RL stage
    has to beat it to earn its cost. The probabilities are those of the key positions.
    """

    def __init__(
        self, key_positions: KeyPositions, calibrated: bool = True, velocity_window: int = VELOCITY_WINDOW
    ) -> None:
        self.key_positions = key_positions
        self.calibrated = calibrated
        self.velocity_window = velocity_window
        self.name = "spline_calibrated" if calibrated else "spline_raw"

    def predict(self, scenes: list[Scene]) -> Prediction:
        key = self.key_positions
        scene_index, agent_index = key.scene_index.astype(np.int64), key.agent_index.astype(np.int64)
        states = agent_states(scenes, scene_index, agent_index, self.velocity_window)
        trajectories = spline_through_key_positions(
            states.position,
            states.velocity,
            key.calibrated if self.calibrated else key.raw,
            key.steps,
            states.num_future,
            states.dt,
        )
        return Prediction(
            trajectories.astype(np.float32), key.probabilities.astype(np.float32), scene_index, agent_index
        )


@dataclass(frozen=True)
class _Paths:
    """R lane paths of one scene: padded centerline polylines and where each agent starts on its path."""

    row: np.ndarray  # [R] the agent's row among the scene's rows, in ascending order
    points: np.ndarray  # [R, P_max, 2], padded by repeating the last point
    num_points: np.ndarray  # [R]
    start_arc_length: np.ndarray  # [R] metres along the path where the agent projects
    lateral_offset: np.ndarray  # [R] metres, positive to the left of the path


def _successor_sequences(
    successors: np.ndarray, lane_length: np.ndarray, start: int, needed: float, limit: int
) -> list[list[int]]:
    """Lane sequences from `start` (every branch, first successor first) covering `needed` metres past it."""
    done: list[list[int]] = []
    stack = [([start], needed)]
    while stack and len(done) < limit:
        sequence, missing = stack.pop()
        following = [int(n) for n in successors[sequence[-1]] if n != NO_LANE and n not in sequence]
        if missing <= 0 or not following:
            done.append(sequence)
            continue
        stack.extend(([*sequence, n], missing - lane_length[n]) for n in reversed(following))
    return done


def _arc_length_on(polylines: np.ndarray, segment_length: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Arc length `[C]` of points `[C, 2]` that lie on their polylines `[C, P, 2]` (e.g. projections).

    The segment holding a point is the one for which going through the point is no detour.
    """
    to_start = np.linalg.norm(points[:, None] - polylines[:, :-1], axis=-1)  # [C, P - 1]
    to_end = np.linalg.norm(polylines[:, 1:] - points[:, None], axis=-1)
    segment = np.argmin(to_start + to_end - segment_length, axis=1)
    cumulative = np.concatenate([np.zeros((len(points), 1)), np.cumsum(segment_length, axis=1)], axis=1)
    rows = np.arange(len(points))
    return cumulative[rows, segment] + to_start[rows, segment]


def _concatenate_lanes(centerlines: np.ndarray, sequences: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """One polyline per lane sequence, dropping each successor's first point (its predecessor's last)."""
    polylines = [
        np.concatenate([centerlines[sequence[0]], *(centerlines[lane, 1:] for lane in sequence[1:])])
        for sequence in sequences
    ]
    num_points = np.array([len(p) for p in polylines], np.int64)
    padded = np.zeros((len(polylines), num_points.max(initial=2), 2))
    for r, polyline in enumerate(polylines):
        padded[r, : len(polyline)] = polyline
        padded[r, len(polyline) :] = polyline[-1]
    return padded, num_points


def _along_polylines(
    points: np.ndarray, num_points: np.ndarray, arc_length: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and unit tangents `[R, F, 2]` at arc lengths `[R, F]` along padded polylines.

    Beyond a polyline's end the last segment is extended straight.
    """
    segments = np.diff(points, axis=1)  # [R, P - 1, 2]
    real = np.arange(segments.shape[1])[None] < (num_points - 1)[:, None]
    length = np.where(real, np.linalg.norm(segments, axis=-1), 0.0)
    cumulative = np.concatenate([np.zeros((len(points), 1)), np.cumsum(length, axis=1)], axis=1)  # [R, P]
    segment = (cumulative[:, None, :] <= arc_length[..., None]).sum(axis=-1) - 1
    segment = np.clip(segment, 0, (num_points - 2)[:, None])  # [R, F]
    start = np.take_along_axis(points, segment[..., None], axis=1)
    tangent = np.take_along_axis(segments, segment[..., None], axis=1)
    tangent = tangent / np.maximum(np.take_along_axis(length, segment, axis=1), 1e-9)[..., None]
    along = arc_length - np.take_along_axis(cumulative, segment, axis=1)
    return start + along[..., None] * tangent, tangent


def _uniform_prediction(trajectories: np.ndarray, states: AgentStates) -> Prediction:
    n, k = trajectories.shape[:2]
    return Prediction(
        trajectories=trajectories.astype(np.float32),
        probabilities=np.full((n, k), 1.0 / k, np.float32),
        scene_index=states.scene_index,
        agent_index=states.agent_index,
    )
