"""MAVLink conventions without a link: NED/FRD -> our FLU world, mode maps, estimator flags and
the velocity command (units, signs, type mask, limits)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from mononav_core.geometry import yaw_of  # noqa: E402
from mononav_vehicles.mavlink import health  # noqa: E402
from mononav_vehicles.mavlink.command import (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED,  # noqa: E402
                                              TYPE_MASK_VELOCITY_YAW_RATE, VelocityLimits, flown_setpoint,
                                              setpoint_frame, velocity_command)
from mononav_vehicles.mavlink.frames import (T_FRD_FLU, T_ned_frd_from_euler, T_ned_frd_from_quaternion,  # noqa: E402
                                             T_world_ned_at_takeoff, body_flu_velocity, ned_to_world_vector)
from mononav_vehicles.mavlink.modes import (ARDUPILOT, ARDUCOPTER_MODES, PX4, autopilot_of, custom_mode_of,  # noqa: E402
                                            mode_name, mode_request)
from mononav_vehicles.mavlink.wire import mavutil  # noqa: E402

HEADING_DEG = 30.0
GROUND = (2.0, -1.0, 0.0)  # the takeoff spot in NED


def world_of(north, east, down, roll=0.0, pitch=0.0, yaw_deg=HEADING_DEG):
    T_world_ned = T_world_ned_at_takeoff(T_ned_frd_from_euler(*GROUND, 0.0, 0.0, math.radians(HEADING_DEG)))
    return T_world_ned @ T_ned_frd_from_euler(north, east, down, roll, pitch, math.radians(yaw_deg)) @ T_FRD_FLU, T_world_ned


def test_the_takeoff_pose_is_the_world_origin_facing_x():
    T, _ = world_of(*GROUND)
    np.testing.assert_allclose(T, np.eye(4), atol=1e-12)


def test_ahead_left_and_up_of_the_takeoff_heading():
    psi = math.radians(HEADING_DEG)
    ahead = np.array([math.cos(psi), math.sin(psi), 0.0])  # NED
    right = np.array([-math.sin(psi), math.cos(psi), 0.0])
    p = np.array(GROUND) + 2.0 * ahead - 1.0 * right + np.array([0.0, 0.0, -1.5])  # 2 m ahead, 1 m left, 1.5 m up
    T, _ = world_of(*p)
    np.testing.assert_allclose(T[:3, 3], [2.0, 1.0, 1.5], atol=1e-12)


def test_turning_left_is_a_positive_world_yaw():
    # NED yaw decreases when turning left (counter-clockwise seen from above).
    T, _ = world_of(*GROUND, yaw_deg=HEADING_DEG - 40.0)
    assert yaw_of(T) == pytest.approx(math.radians(40.0))


def test_nose_up_pitch_and_right_roll_in_flu():
    # MAVLink: positive pitch = nose up, positive roll = right wing down.
    T, _ = world_of(*GROUND, pitch=math.radians(10.0), yaw_deg=HEADING_DEG)
    assert T[2, 0] > 0.15, "the body's forward axis points up"
    T, _ = world_of(*GROUND, roll=math.radians(10.0), yaw_deg=HEADING_DEG)
    assert T[2, 1] > 0.15, "the body's left axis points up when the right wing goes down"


def test_odometry_quaternion_matches_attitude_euler():
    """ODOMETRY's (w, x, y, z) quaternion and ATTITUDE's Z-Y-X angles give the same pose
    (quaternions from pymavlink's own quaternion class)."""
    from pymavlink.quaternion import Quaternion

    rng = np.random.default_rng(3)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-math.pi, math.pi)
        q = Quaternion([roll, pitch, yaw]).q  # pymavlink: from euler (roll, pitch, yaw), stored (w, x, y, z)
        np.testing.assert_allclose(T_ned_frd_from_quaternion(1, 2, 3, q),
                                   T_ned_frd_from_euler(1, 2, 3, roll, pitch, yaw), atol=1e-9)


def test_velocity_north_east_down_in_world_and_body():
    T, T_world_ned = world_of(*GROUND)
    psi = math.radians(HEADING_DEG)
    v_ned = [math.cos(psi) * 0.5, math.sin(psi) * 0.5, -0.2]  # 0.5 m/s along the heading, climbing 0.2 m/s
    v_world = ned_to_world_vector(T_world_ned, v_ned)
    np.testing.assert_allclose(v_world, [0.5, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(body_flu_velocity(T, v_world), [0.5, 0.0, 0.2], atol=1e-12)


def test_velocity_command_signs_units_and_inverse():
    c = velocity_command(0.5, 0.2, 0.3, 1.2, 1.0, height_gain_per_s=1.0)
    assert (c.vx_m_s, c.vy_m_s) == pytest.approx((0.5, -0.2)), "left is -y in FRD"
    assert c.vz_m_s == pytest.approx(-0.2), "climbing is -z (down axis)"
    assert c.yaw_rate_rad_s == pytest.approx(-0.3), "counter-clockwise is negative about z down"
    np.testing.assert_allclose(flown_setpoint(c), [0.5, 0.2, 0.2, 0.3])
    assert not c.clamped


def test_type_mask_is_velocity_and_yaw_rate_from_pymavlink_enums():
    m = mavutil().mavlink
    ignored = (m.POSITION_TARGET_TYPEMASK_X_IGNORE | m.POSITION_TARGET_TYPEMASK_Y_IGNORE
               | m.POSITION_TARGET_TYPEMASK_Z_IGNORE | m.POSITION_TARGET_TYPEMASK_AX_IGNORE
               | m.POSITION_TARGET_TYPEMASK_AY_IGNORE | m.POSITION_TARGET_TYPEMASK_AZ_IGNORE
               | m.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
    assert TYPE_MASK_VELOCITY_YAW_RATE == ignored == 1479
    assert not TYPE_MASK_VELOCITY_YAW_RATE & (m.POSITION_TARGET_TYPEMASK_VX_IGNORE
                                              | m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    assert setpoint_frame(ARDUPILOT) == MAV_FRAME_BODY_OFFSET_NED == m.MAV_FRAME_BODY_OFFSET_NED
    assert setpoint_frame(PX4) == MAV_FRAME_BODY_NED == m.MAV_FRAME_BODY_NED


def test_velocity_command_limits_and_refusals():
    limits = VelocityLimits(max_speed_m_s=1.0, max_yaw_rate_rad_s=1.0, max_vertical_speed_m_s=0.5, max_height_m=2.0)
    c = velocity_command(3.0, 4.0, -5.0, 10.0, 0.0, limits=limits)
    assert c.clamped
    assert math.hypot(c.vx_m_s, c.vy_m_s) == pytest.approx(1.0)
    assert c.vx_m_s / -c.vy_m_s == pytest.approx(0.75), "the direction is kept"
    assert c.yaw_rate_rad_s == pytest.approx(1.0) and c.vz_m_s == pytest.approx(-0.5)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="non-finite"):
            velocity_command(bad, 0.0, 0.0, 1.0, 1.0)
        with pytest.raises(ValueError, match="non-finite"):
            velocity_command(0.0, 0.0, 0.0, 1.0, bad)


def test_autopilot_identification_and_mode_maps():
    m = mavutil().mavlink
    assert autopilot_of(m.MAV_AUTOPILOT_ARDUPILOTMEGA) == ARDUPILOT
    assert autopilot_of(m.MAV_AUTOPILOT_PX4) == PX4
    assert autopilot_of(m.MAV_AUTOPILOT_GENERIC) is None
    # ArduCopter's numbers as pymavlink's ardupilotmega dialect lists them (COPTER_MODE enum).
    for name, number in ARDUCOPTER_MODES.items():
        assert getattr(m, f"COPTER_MODE_{name}", number) == number, name
        assert mode_name(ARDUPILOT, number) == name
    assert custom_mode_of(PX4, "OFFBOARD") == 6 << 16
    assert custom_mode_of(PX4, "AUTO.LAND") == (4 << 16) | (6 << 24)
    assert mode_name(PX4, custom_mode_of(PX4, "AUTO.LOITER")) == "AUTO.LOITER"
    assert mode_name(PX4, 3 << 16) == "POSCTL"
    r = mode_request(PX4, "AUTO.LAND")
    assert (r.param1, r.param2, r.param3) == (1, 4, 6)
    assert mode_name(ARDUPILOT, 99) == "MODE(99)"
    with pytest.raises(ValueError, match="unknown PX4 mode"):
        mode_request(PX4, "GUIDED")


def test_estimator_flags():
    assert health.estimate_problem(health.GOOD_FLAGS, "EKF_STATUS_REPORT") is None
    m = mavutil().mavlink
    assert health.POS_HORIZ_REL == m.EKF_POS_HORIZ_REL == m.ESTIMATOR_POS_HORIZ_REL
    assert health.CONST_POS_MODE == m.EKF_CONST_POS_MODE == m.ESTIMATOR_CONST_POS_MODE
    assert health.EKF_UNINITIALIZED == m.EKF_UNINITIALIZED
    no_position = health.ATTITUDE | health.VELOCITY_VERT | health.POS_VERT_ABS | health.CONST_POS_MODE
    problem = health.estimate_problem(no_position, "ESTIMATOR_STATUS")
    assert "relative horizontal position" in problem and "constant-position" in problem
    assert "uninitialised" in health.estimate_problem(health.GOOD_FLAGS | health.EKF_UNINITIALIZED,
                                                      "EKF_STATUS_REPORT")
