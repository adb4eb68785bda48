"""Checked == flown on the Crazyflie (issue 16, 4b) and command limits (issue 14, D23), with the
command model alone (no cflib, no radio)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.testing.planners import fly_setpoints
from mononav_core.types import Setpoint
from mononav_vehicles.crazyflie.hover_command import (
    IDEAL_TRACKING,
    CommandLimits,
    TrackingCalibration,
    hover_at,
    hover_command,
)
from mononav_vehicles.crazyflie.manual import manual_primitive
from mononav_vehicles.crazyflie.params import CrazyflieParams

STEPS = 50  # the 20 Hz setpoint stream over the 1 s primitive would be 20; finer is closer to the plan


def _a07_primitive(direction="left"):
    """The paper's A = 0.7 rad/s, V = 0.5 m/s, T = 1 s primitive, sampled as hover setpoints."""
    prim = manual_primitive(direction, 0.0, 0.5, 0.7, 1.0, 1.0)
    dt = 1.0 / STEPS
    return [prim.setpoint_at((k + 0.5) * dt) for k in range(STEPS)], dt


def _flown(setpoints, dt, calibration, gains):
    """Send each setpoint through hover_command and let an airframe with ``calibration`` fly it."""
    flown = []
    for sp in setpoints:
        c = hover_command(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, *gains, cflib_ccw_sign=1)
        vx, vy, w = calibration.flown(c.vx_m_s, c.vy_m_s, c.yawrate_deg_s)
        flown.append(Setpoint(vx, vy, w, c.height_m, dt))
    return flown


@pytest.mark.parametrize("direction", ["left", "right"])
def test_calibrated_airframe_flies_the_checked_path(direction):
    plan, dt = _a07_primitive(direction)
    checked, checked_yaw = fly_setpoints([Setpoint(s.vx_m_s, s.vy_m_s, s.yaw_rate_rad_s, s.height_m, dt) for s in plan])
    calibration = TrackingCalibration(yvel_gain=0.015, yawrate_gain=1.25)  # the defaults
    flown, flown_yaw = fly_setpoints(_flown(plan, dt, calibration, (0.015, 1.25)))
    assert np.max(np.linalg.norm(flown - checked, axis=1)) < 1e-9
    assert flown_yaw == pytest.approx(checked_yaw, abs=1e-12)


def test_the_paper_gains_on_an_airframe_that_tracks_exactly_leave_the_checked_path():
    """What the calibration claims matters: the same commands, tracked exactly, end 0.41 m off
    (issue 16's figure); with ideal-tracking gains the commands are the plan."""
    plan, dt = _a07_primitive("left")
    checked, _ = fly_setpoints([Setpoint(s.vx_m_s, s.vy_m_s, s.yaw_rate_rad_s, s.height_m, dt) for s in plan])
    off, _ = fly_setpoints(_flown(plan, dt, IDEAL_TRACKING, (0.015, 1.25)))
    deviation = np.linalg.norm(off - checked, axis=1)
    assert 0.35 < deviation.max() < 0.47
    ideal, _ = fly_setpoints(_flown(plan, dt, IDEAL_TRACKING, (0.0, 1.0)))
    assert np.max(np.linalg.norm(ideal - checked, axis=1)) < 1e-9


def test_calibration_round_trip_for_random_setpoints():
    rng = np.random.default_rng(0)
    for _ in range(200):
        vx, vy, w = rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0)
        gains = (rng.uniform(-0.02, 0.02), rng.uniform(0.7, 1.5))
        c = hover_command(vx, vy, w, 1.0, *gains, cflib_ccw_sign=1, limits=CommandLimits(10.0, 1000.0, 3.0))
        assert not c.clamped
        np.testing.assert_allclose(TrackingCalibration(*gains).flown(c.vx_m_s, c.vy_m_s, c.yawrate_deg_s),
                                   (vx, vy, w), atol=1e-12)


@pytest.mark.parametrize("field", ["vx_m_s", "vy_m_s", "yaw_rate_rad_s", "height_m"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_setpoint_is_refused(field, bad):
    values = {"vx_m_s": 0.3, "vy_m_s": 0.0, "yaw_rate_rad_s": 0.2, "height_m": 1.0, field: bad}
    with pytest.raises(ValueError, match=f"non-finite Crazyflie setpoint \\({field}="):
        hover_command(**values)
    if field == "height_m":
        with pytest.raises(ValueError, match="non-finite"):
            hover_at(bad)


def test_commands_are_clamped_to_the_declared_limits():
    limits = CommandLimits(max_speed_m_s=1.0, max_yawrate_deg_s=100.0, max_height_m=2.0)
    c = hover_command(5.0, 3.0, 4.0, 9.0, 0.015, 1.25, 1, limits)
    assert (c.vx_m_s, c.vy_m_s, c.yawrate_deg_s, c.height_m) == (1.0, 1.0, 100.0, 2.0) and c.clamped
    c = hover_command(-5.0, 0.0, -4.0, -1.0, 0.0, 1.0, -1, limits)  # old-cflib sign applied after the clamp
    assert (c.vx_m_s, c.yawrate_deg_s, c.height_m) == (-1.0, 100.0, 0.0) and c.clamped
    inside = hover_command(0.5, 0.0, 0.7, 1.0, 0.015, 1.25, 1, limits)
    assert not inside.clamped and inside.vy_m_s == pytest.approx(0.015 * math.degrees(0.7))
    with pytest.raises(ValueError, match="finite and > 0"):
        CommandLimits(max_speed_m_s=math.nan)


def test_params_declare_the_limits_and_refuse_non_finite_gains():
    p = CrazyflieParams()
    limits = p.command_limits()
    assert (limits.max_speed_m_s, limits.max_yawrate_deg_s, limits.max_height_m) == (1.0, 200.0, 2.0)  # geofence top
    # The paper's manual primitive is inside the envelope: nothing of it is clamped.
    plan, _ = _a07_primitive("left")
    assert not any(hover_command(s.vx_m_s, s.vy_m_s, s.yaw_rate_rad_s, s.height_m, p.yvel_gain, p.yawrate_gain,
                                 1, limits).clamped for s in plan)
    assert CrazyflieParams(geofence_min_m=None, geofence_max_m=None).command_limits().max_height_m == 3.0
    for bad in ({"yvel_gain": math.nan}, {"yawrate_gain": math.inf}, {"max_speed_m_s": 0.0}):
        with pytest.raises(ValidationError):
            CrazyflieParams(**bad)


def test_a_nan_setpoint_never_reaches_the_firmware(tmp_path):
    """Through the vehicle and cflib's link layer: apply() refuses, every packet sent is finite."""
    pytest.importorskip("cflib")
    pytest.importorskip("cv2")
    import crazyflie_test_support as support

    firmware = support.fake.FakeFirmware(name="nan-setpoint", protocol_version=10)
    support.fake.register(firmware)
    vehicle = support.build_vehicle(tmp_path, firmware.uri, height_m=0.6, land_duration_s=0.3)
    try:
        vehicle.start()
        with pytest.raises(ValueError, match="non-finite"):
            vehicle.apply(Setpoint(math.nan, 0.0, 0.0, 0.6, 0.2))
        vehicle.apply(Setpoint(0.2, 0.0, 0.0, 0.6, 0.1))  # the stream goes on with valid setpoints
        vehicle.land()
    finally:
        vehicle.close()
        support.fake.unregister(firmware)
    sent = np.array([r.values[:4] for r in firmware.packets("hover")], dtype=float)
    assert len(sent) > 5 and np.all(np.isfinite(sent))
