"""Hover-setpoint dynamics and odometry of the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle

SMALL = WOLFWHOOP_WT05.scaled(80, 60).to_dict()
IDEAL = {"velocity_time_constant_s": 0, "yaw_rate_time_constant_s": 0, "tilt_with_acceleration": False}


def make(dynamics=None, odometry=None, world=None, seed=0):
    cfg = {
        "world": {"family": "open-hall-columns", "columns": 0, "hall_size_m": [30.0, 30.0], **(world or {})},
        "camera": {"intrinsics": SMALL, "frame_rate_hz": 1.0},
        "dynamics": dynamics or {},
        "odometry": odometry if odometry is not None else {"enabled": False},
    }
    return SimVehicle(SimVehicle.Params.model_validate(cfg), Context(seed=seed))


def test_yaw_rate_primitive_flies_its_closed_form_path():
    """psi' = A sin(pi t / T), x' = V cos psi, y' = V sin psi with ideal tracking (time
    constants 0, odometry off): psi(t) = (A T / pi)(1 - cos(pi t / T))."""
    A, T, V, dt = 0.8, 3.0, 0.8, 0.05
    v = make(dynamics=IDEAL)
    v.start()
    p0 = v.true_state().position_m.copy()
    n = int(round(T / dt))
    for k in range(n):
        rate = A * math.sin(math.pi * (k + 0.5) * dt / T)  # the sine sampled at each setpoint's middle
        assert not v.apply(Setpoint(V, 0.0, rate, 0.4, dt)).collision
    ts = np.linspace(0, T, 3001)
    psi = (A * T / math.pi) * (1 - np.cos(math.pi * ts / T))
    x = np.concatenate([[0], np.cumsum((np.cos(psi[1:]) + np.cos(psi[:-1])) / 2 * np.diff(ts))]) * V
    y = np.concatenate([[0], np.cumsum((np.sin(psi[1:]) + np.sin(psi[:-1])) / 2 * np.diff(ts))]) * V
    end = v.true_state()
    assert end.yaw_rad == pytest.approx(psi[-1], abs=1e-3)
    # Tolerance 1 cm over the 2.4 m path: the piecewise-constant sampling and the first physics
    # step (velocity jumps from 0 to V within it, ~V dt / 2 = 4 mm) are the only differences.
    assert np.linalg.norm(end.position_m[:2] - p0[:2] - [x[-1], y[-1]]) < 0.01
    assert end.height_m == pytest.approx(0.4, abs=0.01)


def test_first_order_velocity_step_response():
    """x(t) = V (t - tau (1 - exp(-t / tau))) for a velocity step from rest."""
    tau, V, t = 0.25, 1.0, 1.5
    v = make(dynamics={"velocity_time_constant_s": tau, "tilt_with_acceleration": False})
    v.start()
    x0 = v.true_state().position_m[0]
    v.apply(Setpoint(V, 0.0, 0.0, 0.4, t))
    s = v.true_state()
    assert s.position_m[0] - x0 == pytest.approx(V * (t - tau * (1 - math.exp(-t / tau))), abs=2e-3)
    assert s.velocity_body_m_s[0] == pytest.approx(V * (1 - math.exp(-t / tau)), abs=1e-6)


def test_limits_clamp_speed_yaw_rate_and_height():
    v = make(dynamics={"max_speed_m_s": 1.0, "max_yaw_rate_deg_s": 90.0, "max_height_m": 1.0})
    v.start()
    v.apply(Setpoint(3.0, 3.0, 10.0, 5.0, 3.0))
    s = v.true_state()
    assert np.hypot(*s.velocity_body_m_s[:2]) == pytest.approx(1.0, abs=1e-3)
    assert s.yaw_rate_rad_s == pytest.approx(math.radians(90), abs=1e-3)
    assert s.height_m <= 1.0 + 1e-9


def test_takeoff_reaches_the_takeoff_height_and_tilt_follows_acceleration():
    v = make(dynamics={"tilt_with_acceleration": True})
    state = v.start()
    assert state.height_m == pytest.approx(0.4, abs=0.02)
    v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.1))  # accelerating forward: nose down
    T = v.true_state().T_world_body
    assert T[2, 0] < -0.05  # the body x axis points below the horizon
    v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 3.0))  # steady: level again
    assert abs(v.true_state().T_world_body[2, 0]) < 1e-3


def test_odometry_off_reports_the_truth():
    v = make(dynamics={}, odometry={"enabled": False})
    v.start()
    for _ in range(5):
        v.apply(Setpoint(0.7, 0.1, 0.4, 0.4, 0.3))
    assert np.allclose(v.observe().state.T_world_body, v.true_state().T_world_body)


def test_default_odometry_drifts_at_a_realistic_level():
    errors, yaw_errors = [], []
    for seed in range(4):
        v = make(odometry={}, seed=seed)  # the defaults
        v.start()
        for _ in range(40):  # 10 s at 1 m/s with a gentle weave
            v.apply(Setpoint(1.0, 0.0, 0.3 * math.sin(v.clock_s()), 0.4, 0.25))
        est, true = v.observe().state, v.true_state()
        errors.append(np.linalg.norm(est.position_m - true.position_m) / v.ground_truth_summary()["true_distance_m"])
        yaw_errors.append(abs(est.yaw_rad - true.yaw_rad))
    # about 3 % of the distance flown (flow-deck class): not zero, not absurd
    assert 0.003 < np.mean(errors) < 0.08, errors
    assert max(yaw_errors) < math.radians(3)
