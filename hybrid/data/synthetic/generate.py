"""The embedded default dataset: one integer seed → one interactive scene, no download.

`generate_scene` draws a map family, a random map, agents with routes and driver parameters,
simulates the traffic, tracks it with a bicycle model, picks one focal agent (preferring agents
that approach a branch or manoeuvre) and adds observation noise and track dropout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.core.console import progress as console_progress
from hybrid.data.config import SyntheticConfig
from hybrid.data.modality import INTERACTION_DISTANCE, MIN_LANE_CHANGE_DISTANCE, is_interactive, lane_change_targets
from hybrid.data.scene import NO_LANE, Agents, DrivableArea, Lanes, Scene
from hybrid.data.synthetic.maps import RoadMap, make_map, to_scene_map
from hybrid.data.synthetic.traffic import Motion, Setup, sample_routes, simulate, spawn

MAX_ATTEMPTS = 8  # maps redrawn when no agent stays on the map for the whole horizon
SCENES_PER_BATCH = 32  # scenes simulated together; results do not depend on it
SCENES_PER_CHUNK = 4 * SCENES_PER_BATCH  # scenes drawn before batching them by size
SPONTANEOUS_LANE_CHANGE = 0.04  # chance per decision that a driver changes lanes without a gain, when safe
# focal choice weights, measured on the default mix (~0.78 of focal agents multi-modal, ~0.32 reach a
# lane-graph branch, ~0.32 interactive): a driver who reaches a branch within the future is about
# BRANCH_WEIGHT times as likely as one with a single route, one who can change lanes LANE_CHANGE_WEIGHT
# times, and one whose constant-velocity extrapolation runs into another agent INTERACTION_WEIGHT times
BRANCH_WEIGHT = 100.0
LANE_CHANGE_WEIGHT = 8.0
INTERACTION_WEIGHT = 40.0


def generate_scene(config: SyntheticConfig, num_observed: int, num_future: int, dt: float, seed: int) -> Scene:
    """One scene, fully determined by `seed` (and the config and horizon)."""
    return _generate(config, num_observed, num_future, dt, [seed])[0]


def generate_scenes(
    config: SyntheticConfig,
    num_observed: int,
    num_future: int,
    dt: float,
    seed: int,
    count: int,
    progress: bool = False,
) -> list[Scene]:
    """`count` scenes; scene i is `generate_scene(..., scene_seed(seed, i))`, simulated in batches for speed."""
    seeds = [scene_seed(seed, i) for i in range(count)]
    scenes: list[Scene] = []
    with console_progress(desc=f"data: {count} synthetic scenes", total=count, unit="scene", enabled=progress) as bar:
        for start in range(0, count, SCENES_PER_CHUNK):
            scenes.extend(_generate(config, num_observed, num_future, dt, seeds[start : start + SCENES_PER_CHUNK]))
            bar.update(min(SCENES_PER_CHUNK, count - start))
    return scenes


def scene_seed(seed: int, index: int) -> int:
    """The integer seed of scene `index` of a dataset seeded with `seed` (numpy SeedSequence)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, np.uint64)[0] >> np.uint64(1))


@dataclass
class _Draft:
    """One scene between drawing its randomness and assembling it."""

    seed: int
    family: str
    rng: np.random.Generator
    road: RoadMap | None = None
    lanes: Lanes | None = None
    drivable_area: DrivableArea | None = None
    setup: Setup | None = None


def _generate(config: SyntheticConfig, num_observed: int, num_future: int, dt: float, seeds: list[int]) -> list[Scene]:
    if num_observed < 2 or num_future < 1:
        raise ValueError(f"need num_observed >= 2 and num_future >= 1, got {num_observed} and {num_future}")
    num_steps = num_observed + num_future
    drafts = [_new_draft(config, seed) for seed in seeds]
    scenes: dict[int, Scene] = {}
    pending = list(range(len(drafts)))
    for _ in range(MAX_ATTEMPTS):
        for i in pending:
            _draw(drafts[i], config, num_steps, dt)
        # batch scenes of similar size together: less padding, and the results do not depend on batching
        by_size = sorted(pending, key=lambda i: len(drafts[i].setup.station))
        batches = [by_size[k : k + SCENES_PER_BATCH] for k in range(0, len(by_size), SCENES_PER_BATCH)]
        retry = []
        for batch in batches:
            motions = simulate([drafts[i].setup for i in batch], num_steps, dt)
            for i, motion in zip(batch, motions, strict=True):
                if motion.plan.on_map.all(0).any():
                    scenes[i] = _assemble(drafts[i], motion, config, num_observed, dt)
                else:  # nobody stays on the map for the whole horizon: this scene's generator draws a new map
                    retry.append(i)
        pending = sorted(retry)
        if not pending:
            return [scenes[i] for i in range(len(drafts))]
    failed = [drafts[i].seed for i in pending]
    raise RuntimeError(f"synthetic seeds {failed}: no agent stayed on the map in {MAX_ATTEMPTS} maps")


def _new_draft(config: SyntheticConfig, seed: int) -> _Draft:
    """The scene's own generator, and the map family it draws first."""
    names = sorted(name for name, weight in config.families.items() if weight > 0)
    weights = np.array([config.families[name] for name in names], float)
    rng = np.random.default_rng(seed)
    return _Draft(seed, names[int(rng.choice(len(names), p=weights / weights.sum()))], rng)


def _draw(draft: _Draft, config: SyntheticConfig, num_steps: int, dt: float) -> None:
    """Everything random before the simulation: map, agents, routes, lane-change whims."""
    rng = draft.rng
    road = make_map(draft.family, rng, num_steps * dt)
    lanes, drivable_area = to_scene_map(road, num_steps, dt)
    first_lane, station, drivers = spawn(
        road, config.min_agents, config.max_agents, config.density, rng, config.gap_scale
    )
    routes = sample_routes(road, first_lane, rng)
    spontaneous = rng.random((num_steps, len(station))) < SPONTANEOUS_LANE_CHANGE
    draft.road, draft.lanes, draft.drivable_area = road, lanes, drivable_area
    draft.setup = Setup(road, lanes.traffic_light, routes, drivers, station, spontaneous)


def _assemble(draft: _Draft, motion: Motion, config: SyntheticConfig, num_observed: int, dt: float) -> Scene:
    """Focal choice, dropout, observation noise and the Scene itself."""
    rng, setup, plan = draft.rng, draft.setup, motion.plan
    num_agents, num_steps = motion.heading.shape
    focal = _choose_focal(draft, motion, num_observed, dt, rng)
    valid = plan.on_map.T & _dropout(num_agents, num_steps, config.dropout_probability, focal, rng)
    noise = rng.normal(0.0, config.position_noise, motion.position.shape) if config.position_noise > 0 else 0.0
    position = motion.position + noise
    velocity = motion.speed[..., None] * np.stack([np.cos(motion.heading), np.sin(motion.heading)], axis=-1)
    is_focal = np.zeros(num_agents, bool)
    is_focal[focal] = True
    mask = valid[..., None]
    agents = Agents(
        id=np.array([str(i) for i in range(num_agents)]),
        type=setup.drivers.type,
        position=np.where(mask, position, 0.0).astype(np.float32),
        heading=np.where(valid, motion.heading, 0.0).astype(np.float32),
        velocity=np.where(mask, velocity, 0.0).astype(np.float32),
        valid=valid,
        focal=is_focal,
        scored=valid[:, num_observed:].all(1),
    ).subset(np.flatnonzero(valid.sum(1) >= 2))
    scene = Scene(
        scene_id=f"synthetic-{draft.family}-{draft.seed}",
        source="synthetic",
        city=draft.family,
        num_observed=num_observed,
        dt=dt,
        agents=agents,
        lanes=draft.lanes,
        drivable_area=draft.drivable_area,
        metadata={"seed": int(draft.seed), "family": draft.family},
    )
    scene.metadata["interactive"] = is_interactive(scene)
    return scene


def _choose_focal(draft: _Draft, motion: Motion, num_observed: int, dt: float, rng: np.random.Generator) -> int:
    """Among agents that stay on the map, prefer those with more than one feasible future (they reach
    a branch of the lane graph or can change lanes, as `modality.focal_route_count` counts it) and
    those that interact (their constant-velocity extrapolation runs into another agent) or manoeuvre."""
    road, routes, plan, now = draft.road, draft.setup.routes, motion.plan, num_observed - 1
    travel = plan.station[-1] - plan.station[now]
    branching = np.array([len(s) > 1 for s in road.successors] + [False])
    lane_end = routes.start + np.append(road.length, 0.0)[routes.lanes]
    reaches = (lane_end >= plan.station[now][:, None]) & (lane_end < plan.station[-1][:, None])
    branch = (branching[routes.lanes] & reaches).any(1)
    changeable = np.append((lane_change_targets(draft.lanes) != NO_LANE).any(1), False)
    change_now = changeable[plan.lane[now]] & (travel >= MIN_LANE_CHANGE_DISTANCE)
    entered_with_room = (routes.start > plan.station[now][:, None]) & (
        routes.start <= plan.station[-1][:, None] - MIN_LANE_CHANGE_DISTANCE
    )
    change_later = (changeable[routes.lanes] & entered_with_room).any(1)
    future_speed = plan.speed[now:]
    braking = future_speed.max(0) - future_speed.min(0) > 2.5
    lane_change = np.abs(plan.lateral[now:].max(0) - plan.lateral[now:].min(0)) > 1.0
    turning = np.append(road.is_intersection, False)[plan.lane[now:]].any(0)
    yaw = np.angle(np.exp(1j * (motion.heading[:, now] - motion.heading[:, max(now - 5, 0)])))
    turning_now = np.abs(yaw) > 0.08  # its constant-velocity extrapolation leaves the lane
    manoeuvre = braking | lane_change | turning
    interacts = _runs_into_others(motion, now, dt)
    choice = 1.0 + np.where(branch, BRANCH_WEIGHT, np.where(change_now | change_later, LANE_CHANGE_WEIGHT, 0.0))
    score = choice * (1.0 + 2.0 * manoeuvre + 5.0 * turning_now + INTERACTION_WEIGHT * interacts)
    weight = np.where(plan.on_map.all(0), score, 0.0)
    return int(rng.choice(len(weight), p=weight / weight.sum()))


def _runs_into_others(motion: Motion, now: int, dt: float) -> np.ndarray:
    """[A] whether each agent's constant-velocity extrapolation passes within
    `INTERACTION_DISTANCE` of another on-map agent's true position at the same future step."""
    heading, speed = motion.heading[:, now], motion.speed[:, now]
    steps = dt * np.arange(1, motion.heading.shape[1] - now)[None, :]
    cv_x = motion.position[:, now, 0:1] + steps * (speed * np.cos(heading))[:, None]  # [A, F]
    cv_y = motion.position[:, now, 1:2] + steps * (speed * np.sin(heading))[:, None]
    true_x, true_y = motion.position[:, now + 1 :, 0], motion.position[:, now + 1 :, 1]
    dx, dy = cv_x[:, None] - true_x[None], cv_y[:, None] - true_y[None]  # [A, A, F]
    close = (dx * dx + dy * dy < INTERACTION_DISTANCE**2) & motion.plan.on_map[now + 1 :].T[None]
    close[np.arange(len(heading)), np.arange(len(heading))] = False
    return close.any((1, 2))


def _dropout(num_agents: int, num_steps: int, probability: float, focal: int, rng: np.random.Generator) -> np.ndarray:
    """[A, T] validity of tracks that appear late or vanish early; the focal track is always complete."""
    steps = np.arange(num_steps)[None, :]
    drop = rng.random(num_agents) < probability
    drop[focal] = False
    appears = rng.random(num_agents) < 0.5
    cut = rng.integers(1, max(2, num_steps - 1), num_agents)[:, None]
    late = appears[:, None] & (steps >= cut)
    early = ~appears[:, None] & (steps < cut)
    return np.where(drop[:, None], late | early, True)
