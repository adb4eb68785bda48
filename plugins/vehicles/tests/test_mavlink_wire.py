"""What the vehicle puts on the wire, decoded by the stand-in (a real MAVLink 2 peer on
127.0.0.1): heartbeats, requested streams, the command sequence of each autopilot, and every
velocity setpoint's frame, type mask, values and rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.mavlink.command import TYPE_MASK_VELOCITY_YAW_RATE  # noqa: E402
from mononav_vehicles.mavlink.modes import custom_mode_of  # noqa: E402
from mononav_vehicles.mavlink.standin import (CMD_COMPONENT_ARM_DISARM, CMD_DO_SET_MODE, CMD_NAV_LAND,  # noqa: E402
                                              CMD_NAV_TAKEOFF, CMD_SET_MESSAGE_INTERVAL)

from test_mavlink_helpers import build_vehicle, running_standin, wait_until  # noqa: E402

MSG_ID = {"LOCAL_POSITION_NED": 32, "ATTITUDE": 30, "ODOMETRY": 331, "EKF_STATUS_REPORT": 193,
          "ESTIMATOR_STATUS": 230, "SYS_STATUS": 1, "EXTENDED_SYS_STATE": 245}
FRAME = {"ardupilot": 9, "px4": 8}  # MAV_FRAME_BODY_OFFSET_NED, MAV_FRAME_BODY_NED


def _fly(flavour):
    with running_standin(flavour) as standin:
        vehicle = build_vehicle(standin.connection_for_vehicle)
        try:
            state = vehicle.start()
            turn_from_ms = int(vehicle.clock_s() * 1000)
            events = vehicle.apply(Setpoint(0.4, 0.2, 0.3, 0.5, 0.6))  # forward, left, turning left
            turn_to_ms = int(vehicle.clock_s() * 1000)
            after = vehicle.observe().state
            vehicle.hover(0.2)
            vehicle.land()
            assert wait_until(lambda: not standin.armed, 5.0)
        finally:
            vehicle.close()
        return standin, vehicle, state, events, after, (turn_from_ms, turn_to_ms)


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def flight(request):
    return request.param, *_fly(request.param)


def test_heartbeats_and_identification(flight):
    flavour, standin, vehicle, *_ = flight
    assert vehicle.autopilot == flavour
    ours = standin.messages("HEARTBEAT")
    assert ours and all(h.fields["type"] == 6 and h.fields["autopilot"] == 8 for h in ours), "we are a GCS"


def test_streams_requested_at_the_configured_rates(flight):
    flavour, standin, vehicle, *_ = flight
    p = vehicle.params
    requested = {int(c.fields["param1"]): c.fields["param2"] for c in standin.commands(CMD_SET_MESSAGE_INTERVAL)}
    pose = ["LOCAL_POSITION_NED", "ATTITUDE"] if flavour == "ardupilot" else ["ODOMETRY"]
    estimator = "EKF_STATUS_REPORT" if flavour == "ardupilot" else "ESTIMATOR_STATUS"
    for name in pose:
        assert requested[MSG_ID[name]] == pytest.approx(1e6 / p.state_rate_hz)
    for name in (estimator, "SYS_STATUS", "EXTENDED_SYS_STATE"):
        assert requested[MSG_ID[name]] == pytest.approx(1e6 / p.health_rate_hz)


def test_command_sequence(flight):
    flavour, standin, *_ = flight
    cmds = [c for c in standin.commands() if c.fields["command"] != CMD_SET_MESSAGE_INTERVAL]
    seq = [(c.fields["command"], c.fields["param1"], c.fields["param2"], c.fields["param3"], c.fields["param7"])
           for c in cmds]
    if flavour == "ardupilot":
        assert [s[0] for s in seq] == [CMD_DO_SET_MODE, CMD_COMPONENT_ARM_DISARM, CMD_NAV_TAKEOFF, CMD_DO_SET_MODE]
        assert seq[0][2] == custom_mode_of("ardupilot", "GUIDED") == 4
        assert seq[1][1] == 1, "arm"
        assert seq[2][4] == pytest.approx(0.5), "takeoff altitude = height_m"
        assert seq[3][2] == custom_mode_of("ardupilot", "LAND") == 9
        first_setpoint = standin.messages("SET_POSITION_TARGET_LOCAL_NED")[0].time_s
        assert first_setpoint > cmds[2].time_s, "velocity targets only after the takeoff command"
    else:
        assert [s[0] for s in seq] == [CMD_DO_SET_MODE, CMD_COMPONENT_ARM_DISARM, CMD_NAV_LAND]
        assert (seq[0][2], seq[0][3]) == (6, 0), "OFFBOARD: main mode 6"
        setpoints = standin.messages("SET_POSITION_TARGET_LOCAL_NED")
        assert len([s for s in setpoints if s.time_s < cmds[0].time_s]) >= 5, "PX4 needs the stream before OFFBOARD"
    assert standin.on_ground and not standin.armed


def test_every_setpoint_is_a_bounded_body_velocity(flight):
    flavour, standin, vehicle, *_ = flight
    setpoints = standin.messages("SET_POSITION_TARGET_LOCAL_NED")
    assert len(setpoints) >= 10
    p = vehicle.params
    for s in setpoints:
        f = s.fields
        assert f["type_mask"] == TYPE_MASK_VELOCITY_YAW_RATE
        assert f["coordinate_frame"] == FRAME[flavour]
        assert (f["target_system"], f["target_component"]) == (1, 1)
        v = [f["vx"], f["vy"], f["vz"], f["yaw_rate"]]
        assert all(math.isfinite(x) for x in v)
        assert math.hypot(f["vx"], f["vy"]) <= p.max_speed_m_s + 1e-6
        assert abs(f["vz"]) <= p.max_vertical_speed_m_s + 1e-6
        assert abs(f["yaw_rate"]) <= math.radians(p.max_yaw_rate_deg_s) + 1e-6


def test_the_planner_setpoint_in_frd_and_its_effect(flight):
    flavour, standin, vehicle, start, events, after, (t0, t1) = flight
    assert not events.must_land, events.message
    during = [s.fields for s in standin.messages("SET_POSITION_TARGET_LOCAL_NED") if t0 + 60 < s.fields["time_boot_ms"] < t1]
    assert during, "setpoints streamed while apply flew the planner's"  # how many: the scheduler's
    for f in during:
        assert (f["vx"], f["vy"], f["yaw_rate"]) == pytest.approx((0.4, -0.2, -0.3)), "FLU -> FRD: left and ccw flip"
    # ... and the vehicle moved forward and left and turned left in our world frame.
    moved = after.position_m - start.position_m
    assert moved[0] > 0.1 and moved[1] > 0.03 and after.yaw_rad > 0.1


def test_setpoint_rate(flight):
    """The stamps our stream put in time_boot_ms: one stream, in order, never faster than
    setpoint_rate_hz (its schedule never runs ahead of one setpoint a period). How close a
    loaded machine keeps it to 20 Hz, and so under PX4's 0.5-1 s OFFBOARD timeout, is the
    scheduler's business, not something this code can promise a test."""
    flavour, standin, vehicle, *_ = flight
    stamps = np.array([s.fields["time_boot_ms"] for s in standin.messages("SET_POSITION_TARGET_LOCAL_NED")])
    gaps = np.diff(stamps)
    assert len(stamps) > 2 and np.all(gaps > 0), "one stream, in order"
    period_ms = 1000.0 / vehicle.params.setpoint_rate_hz
    assert vehicle.params.setpoint_rate_hz == 20.0
    assert len(stamps) <= (stamps[-1] - stamps[0]) / period_ms + 2, "never faster than setpoint_rate_hz"
