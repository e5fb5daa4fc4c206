"""A non-learned kinematic reference: pure-pursuit steering and proportional speed control along the key path.

It drives the env's own bicycle model (`hybrid.rl.vehicle.bicycle_step`) with the env's own action, so a
tracked trajectory obeys everything the env enforces, and it stays inside the feasibility limits by
construction: the steering command keeps the lateral acceleration v²·tan(δ)/L at or below
`tracker.max_lateral_acceleration`, the speed command keeps longitudinal and lateral acceleration together
at or below `tracker.max_acceleration` (and the speed change at or below `env.max_speed_increment` per
step), and the curvature tan(δ)/L stays at or below tan(`env.max_steer`)/L; with the env's bounds inside
the metric's (`conf/env/kinematic.yaml`) that is inside `eval.max_acceleration` and `eval.max_curvature`.

The path it tracks is the time-aware key path of the env (`SubSceneVecEnv.key_path`): where the agent
should be after each episode step, linear in time from its start through its key positions at their key
steps. The row answers the question a reader asks of the RL stage: does learning add anything over a
controller that is told the same key positions?
"""

from __future__ import annotations

import numpy as np

from hybrid.core.geometry import to_frame
from hybrid.rl.config import EnvConfig, TrackerConfig
from hybrid.rl.vehicle import VehicleState

_MIN_TARGET_DISTANCE = 0.05  # m, a lookahead point closer than this gives no direction: keep the steering straight


class KeyTracker:
    """`act(state, key_path, t)`: the env action [S, 2] in [-1, 1] (steering increment, speed increment)."""

    def __init__(self, env_cfg: EnvConfig, cfg: TrackerConfig, dt: float) -> None:
        if not env_cfg.kinematics:
            raise ValueError("the tracker drives the bicycle model: it needs env.kinematics=true (env=kinematic)")
        self.env_cfg, self.cfg, self.dt = env_cfg, cfg, dt

    def act(self, state: VehicleState, key_path: np.ndarray, t: int) -> np.ndarray:
        """Action for episode step `t + 1`, from the state after `t` steps and the path [S, H, 2] (the
        position the agent should have after each of the H steps)."""
        env, cfg, dt = self.env_cfg, self.cfg, self.dt
        horizon = key_path.shape[1]
        here = key_path[:, t - 1] if t > 0 else state.position  # where the agent should be now
        target = key_path[:, min(t, horizon - 1)]  # where it should be after this step
        path_speed = np.linalg.norm(target - here, axis=-1) / dt
        cos, sin = np.cos(state.heading), np.sin(state.heading)
        lag = (here[:, 0] - state.position[:, 0]) * cos + (here[:, 1] - state.position[:, 1]) * sin
        wanted_speed = np.clip(path_speed + cfg.speed_gain * lag, 0.0, env.max_speed)
        speed_action = np.clip((wanted_speed - state.speed) / env.max_speed_increment, -1.0, 1.0)
        next_speed = np.clip(state.speed + speed_action * env.max_speed_increment, 0.0, env.max_speed)

        ahead = key_path[:, min(t + cfg.lookahead_steps - 1, horizon - 1)]
        forward, left = to_frame(ahead - state.position, cos, sin).T
        distance = np.hypot(forward, left)
        lookahead = np.maximum(distance, cfg.min_lookahead)
        curvature = np.where(distance > _MIN_TARGET_DISTANCE, 2.0 * left / lookahead**2, 0.0)  # 2 sin α / l_d
        lateral_bound = cfg.max_lateral_acceleration / np.maximum(next_speed, 1e-3) ** 2
        curvature_bound = np.minimum(np.tan(env.max_steer) / env.wheelbase, lateral_bound)
        curvature = np.clip(curvature, -curvature_bound, curvature_bound)
        wanted_steer = np.arctan(curvature * env.wheelbase)
        steer_action = np.clip((wanted_steer - state.steer) / env.max_steer_increment, -1.0, 1.0)
        # the steering increment is bounded too: where it cannot reach a steering angle inside the lateral
        # bound in one step, brake instead so that the lateral acceleration stays inside it
        reached = np.clip(state.steer + steer_action * env.max_steer_increment, -env.max_steer, env.max_steer)
        reached_curvature = np.maximum(np.abs(np.tan(reached)), 1e-9) / env.wheelbase
        allowed_speed = np.sqrt(cfg.max_lateral_acceleration / reached_curvature)
        capped = np.minimum(next_speed, allowed_speed)
        speed_action = np.clip((capped - state.speed) / env.max_speed_increment, -1.0, speed_action)
        # the friction circle: what the turn leaves of `max_acceleration` bounds the speed change (twice: the
        # second pass sees the lateral acceleration at the speed the first one allowed)
        for _ in range(2):
            speed = np.clip(state.speed + speed_action * env.max_speed_increment, 0.0, env.max_speed)
            lateral = speed**2 * reached_curvature
            room = np.sqrt(np.maximum(cfg.max_acceleration**2 - lateral**2, 0.0)) * dt / env.max_speed_increment
            speed_action = np.clip(speed_action, -room, room)
        return np.stack([steer_action, speed_action], axis=-1).astype(np.float32)
