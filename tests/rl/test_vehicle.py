import numpy as np
import pytest

from hybrid.core.geometry import wrap_angle
from hybrid.rl import vehicle
from hybrid.rl.config import EnvConfig

DT = 0.1


def _start(speed: float, cfg: EnvConfig, steer: float = 0.0) -> vehicle.VehicleState:
    state = vehicle.initial_state(np.zeros((1, 2)), np.zeros(1), np.array([[speed, 0.0]]), np.zeros(1), cfg)
    state.steer[:] = steer
    return state


def test_straight_line_at_constant_speed():
    cfg = EnvConfig()
    state = _start(10.0, cfg)
    for _ in range(10):
        state = vehicle.step(state, np.zeros((1, 2)), cfg, DT)
    np.testing.assert_allclose(state.position[0], [10.0, 0.0], atol=1e-4)
    assert state.heading[0] == pytest.approx(0.0)


def test_constant_steer_follows_circle_of_radius_wheelbase_over_tan_steer():
    cfg = EnvConfig()
    steer, speed, steps = 0.2, 5.0, 40
    state = _start(speed, cfg, steer)
    radius = cfg.wheelbase / np.tan(steer)
    for _ in range(steps):
        state = vehicle.step(state, np.zeros((1, 2)), cfg, DT)
    angle = speed * steps * DT / radius
    expected = [radius * np.sin(angle), radius * (1 - np.cos(angle))]
    np.testing.assert_allclose(state.position[0], expected, atol=1e-3)
    assert state.heading[0] == pytest.approx(wrap_angle(np.array(angle)), abs=1e-5)
    assert state.yaw_rate[0] == pytest.approx(speed / radius, rel=1e-5)


def test_increments_and_limits():
    cfg = EnvConfig()
    state = _start(1.0, cfg)
    state = vehicle.step(state, np.array([[1.0, 1.0]]), cfg, DT)
    assert state.steer[0] == pytest.approx(cfg.max_steer_increment)
    assert state.speed[0] == pytest.approx(1.0 + cfg.max_speed_increment)
    assert state.accel[0] == pytest.approx(cfg.max_speed_increment / DT)
    assert state.angle_increment[0] == pytest.approx(cfg.max_steer_increment)
    for _ in range(100):
        state = vehicle.step(state, np.array([[5.0, 5.0]]), cfg, DT)  # clipped to [-1, 1]
    assert state.steer[0] == pytest.approx(cfg.max_steer)
    assert state.speed[0] == pytest.approx(cfg.max_speed)
    for _ in range(100):
        state = vehicle.step(state, np.array([[-1.0, -1.0]]), cfg, DT)
    assert state.speed[0] == 0.0 and state.steer[0] == pytest.approx(-cfg.max_steer)


def test_point_mass_velocity_increment_in_agent_frame():
    cfg = EnvConfig(kinematics=False)
    state = vehicle.initial_state(np.zeros((1, 2)), np.array([np.pi / 2]), np.array([[0.0, 2.0]]), np.zeros(1), cfg)
    state = vehicle.step(state, np.array([[1.0, 0.0]]), cfg, DT)  # forward = +y here
    np.testing.assert_allclose(state.velocity[0], [0.0, 2.0 + cfg.max_speed_increment], atol=1e-6)
    state = vehicle.step(state, np.array([[0.0, 1.0]]), cfg, DT)  # lateral = left of +y = -x
    np.testing.assert_allclose(state.velocity[0], [-cfg.max_speed_increment, 2.0 + cfg.max_speed_increment], atol=1e-6)
    assert state.angle_increment[0] > 0  # turned left
    assert state.steer[0] == 0.0
