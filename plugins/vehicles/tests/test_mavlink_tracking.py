"""Checked == flown on a MAVLink vehicle (issue 16): the velocity commands the vehicle sends for a
plan, flown by the stand-in's autopilot model (body velocity turned into NED at the heading of
the moment each command arrives, held until the next one), follow the path the planners check
(``fly_setpoints``: constant body velocity and yaw rate per setpoint) within the heading-lag
bound of command.py. Stepped deterministically, without sockets or threads."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from mononav_core.testing.planners import fly_setpoints  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.crazyflie.manual import manual_primitive  # noqa: E402
from mononav_vehicles.mavlink.command import heading_lag_bound_m, setpoint_frame, velocity_command  # noqa: E402
from mononav_vehicles.mavlink.modes import GUIDED_MODE  # noqa: E402
from mononav_vehicles.mavlink.standin import AutopilotStandin  # noqa: E402
from mononav_vehicles.mavlink.wire import mavutil  # noqa: E402

RATE_HZ = 20.0
SUBSTEPS = 10


def _fly_on_standin(flavour, setpoints):
    """Send each setpoint as the vehicle's command stream would (one command per 1/RATE_HZ)
    and step the stand-in's dynamics; returns the world x, y at each setpoint boundary."""
    m = mavutil().mavlink
    standin = AutopilotStandin(flavour)  # not started: its model is driven by hand here
    standin.armed, standin.mode = True, GUIDED_MODE[flavour]
    standin._body.down_m = -1.0  # airborne at 1 m
    standin._ground_down_m = 0.0
    out = [(0.0, 0.0)]
    for sp in setpoints:
        ticks = round(sp.duration_s * RATE_HZ)
        for _ in range(ticks):
            c = velocity_command(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, 1.0, standin.height_m)
            msg = m.MAVLink_set_position_target_local_ned_message(*c.fields(0, 1, 1, setpoint_frame(flavour)))
            standin._setpoint(msg, time.monotonic())
            for _ in range(SUBSTEPS):
                standin._step(1.0 / RATE_HZ / SUBSTEPS)
        north, east, _ = standin.position_ned_m
        out.append((north, -east))  # start heading north: world x = north, y = west
    return np.array(out), -standin.yaw_rad


def _primitive(direction):
    """The paper's sharpest primitive (V 0.5 m/s, A 0.7 rad/s, T 1 s) as 20 setpoints of 0.05 s."""
    prim = manual_primitive(direction, 0.0, 0.5, 0.7, 1.0, 1.0)
    dt = 1.0 / RATE_HZ
    return [Setpoint(*_fields(prim.setpoint_at((k + 0.5) * dt)), dt) for k in range(int(RATE_HZ))]


def _fields(sp):
    return sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_commands_fly_the_checked_primitive(flavour, direction):
    plan = _primitive(direction)
    checked, checked_yaw = fly_setpoints(plan)
    flown, flown_yaw = _fly_on_standin(flavour, plan)
    deviation = float(np.max(np.linalg.norm(flown - checked, axis=1)))
    bound = heading_lag_bound_m(0.5, 0.7, 1.0, RATE_HZ)
    assert deviation <= bound, (deviation, bound)
    assert flown_yaw == pytest.approx(checked_yaw, abs=1e-9), "the yaw rate is flown exactly"
    # The turn goes the planned way: left is +y.
    assert math.copysign(1.0, flown[-1, 1]) == (1.0 if direction == "left" else -1.0)


def test_a_lateral_and_forward_plan_with_a_turn():
    """Strafing while turning (recoveries and the horizon planner fly vy too)."""
    plan = [Setpoint(0.3, -0.2, 0.4, 1.0, 1.0), Setpoint(0.0, 0.25, -0.6, 1.0, 1.0), Setpoint(0.5, 0.0, 0.0, 1.0, 1.0)]
    checked, _ = fly_setpoints(plan)
    flown, _ = _fly_on_standin("ardupilot", plan)
    bound = sum(heading_lag_bound_m(math.hypot(s.vx_m_s, s.vy_m_s), s.yaw_rate_rad_s, s.duration_s, RATE_HZ)
                for s in plan)
    assert float(np.max(np.linalg.norm(flown - checked, axis=1))) <= bound
