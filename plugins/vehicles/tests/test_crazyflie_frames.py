"""Frame conversion (against the demo dataset's facts), hover-command conversion, primitives, params."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial.transform import Rotation

from mononav_core.frames import T_BODY_CAMERA_FORWARD, mononav_pose_to_T_world_camera
from mononav_vehicles.crazyflie.frames import crazyflie_state_to_mononav_pose, crazyflie_state_to_T_world_body
from mononav_core.geometry import invert
from mononav_vehicles.crazyflie.hover_command import hover_command
from mononav_vehicles.crazyflie.manual import KEY_BINDINGS, manual_primitive
from mononav_vehicles.crazyflie.params import CrazyflieParams
from mononav_vehicles.crazyflie.state_history import StateHistory, StateSample

REPO = Path(__file__).resolve().parents[3]
DEMO = (REPO / ".." / "shared" / "datasets" / "mononav-demo-hallway").resolve()
M = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _states(n=20, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (*rng.uniform(-5, 5, 2), rng.uniform(0, 2), *rng.uniform(-20, 20, 2), rng.uniform(-180, 180))


def test_state_to_mononav_pose_matches_the_dataset_readme_formula():
    """README: position (-y, -z, x), rotation M R M^T, R = Euler 'xyz' (roll, -pitch, yaw) in degrees."""
    for x, y, z, roll, pitch, yaw in _states():
        pose = crazyflie_state_to_mononav_pose(x, y, z, roll, pitch, yaw)
        R = Rotation.from_euler("xyz", [roll, -pitch, yaw], degrees=True).as_matrix()
        np.testing.assert_allclose(pose[:3, 3], [-y, -z, x], atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], M @ R @ M.T, atol=1e-12)
        np.testing.assert_allclose(pose[3], [0, 0, 0, 1])


def test_our_world_frame_is_the_crazyflie_frame():
    """x forward, y left, z up: a state 1 m up, yawed 90 deg left, looks along world +y."""
    T = crazyflie_state_to_T_world_body(2.0, 1.0, 1.0, 0.0, 0.0, 90.0)
    np.testing.assert_allclose(T[:3, 3], [2.0, 1.0, 1.0])
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # body forward = world left
    # The logged pitch is left-handed (Crazyflie legacy): +10 deg is nose up, forward tilts towards +z,
    # while a right-handed rotation about body y (left) would put the nose down.
    nose_up = crazyflie_state_to_T_world_body(0, 0, 1, 0.0, 10.0, 0.0)
    assert nose_up[2, 0] == pytest.approx(math.sin(math.radians(10.0)))


@pytest.mark.skipif(not DEMO.is_dir(), reason=f"demo dataset not found at {DEMO}")
def test_demo_flight_poses_round_trip_through_crazyflie_states():
    """Every demo pose is a Crazyflie state through crazyflie_state_to_mononav_pose, and the flight
    is the one the README describes: ~1 m high, ~6 m forward, then left to x_rdf = -4.2 m."""
    files = sorted((DEMO / "crazyflie-poses").glob("crazyflie_frame-*.pose.txt"))
    assert len(files) == 91
    positions = []
    for path in files:
        pose = np.loadtxt(path)
        T_world_body = mononav_pose_to_T_world_camera(pose) @ invert(T_BODY_CAMERA_FORWARD)
        roll, neg_pitch, yaw = Rotation.from_matrix(T_world_body[:3, :3]).as_euler("xyz", degrees=True)
        x, y, z = T_world_body[:3, 3]
        np.testing.assert_allclose(crazyflie_state_to_mononav_pose(x, y, z, roll, -neg_pitch, yaw), pose, atol=1e-9)
        assert abs(roll) < 15 and abs(neg_pitch) < 15, "a hovering quadrotor stays nearly level"
        positions.append((x, y, z))
        # README: height above the floor is about -y_rdf.
        assert z == pytest.approx(-pose[1, 3])
    positions = np.array(positions)
    assert np.all(np.abs(positions[:, 2] - 1.0) < 0.2), "flown at about 1.0 m"
    assert positions[-1, 0] == pytest.approx(6.0, abs=0.3), "about 6 m forward"
    assert positions[-1, 1] == pytest.approx(4.2, abs=0.2), "turned left: x_rdf = -4.2 m is y = +4.2 m"


def test_hover_command_gains_sign_and_units():
    c = hover_command(0.5, 0.0, 0.7, 1.0, yvel_gain=0.015, yawrate_gain=1.25, cflib_ccw_sign=1)
    assert c.vx_m_s == 0.5 and c.height_m == 1.0
    assert c.yawrate_deg_s == pytest.approx(math.degrees(0.7) * 1.25)
    assert c.vy_m_s == pytest.approx(0.015 * math.degrees(0.7))  # toward the (left) turn
    right = hover_command(0.5, 0.1, -0.7, 1.0, cflib_ccw_sign=1)
    assert right.yawrate_deg_s < 0 and right.vy_m_s == pytest.approx(0.1 - 0.015 * math.degrees(0.7))
    old_cflib = hover_command(0.5, 0.0, 0.7, 1.0, cflib_ccw_sign=-1)
    assert old_cflib.yawrate_deg_s == pytest.approx(-c.yawrate_deg_s) and old_cflib.vy_m_s == c.vy_m_s


def test_original_mononav_command_for_the_left_primitive():
    """The original (old cflib, clockwise-positive) sent yawrate = -A sin(pi t/T) deg/s * 1.25 and
    yvel = +A sin(...) deg/s * 0.015 for its left-most primitive; ours is the same turn."""
    A, T, t = 0.7, 1.0, 0.3
    original_yawrate_cw = -A * math.sin(math.pi * t / T) * 180 / math.pi
    original_yvel = -original_yawrate_cw * 0.015
    sp = manual_primitive("left", 0.0, 0.5, A, T, 1.0).setpoint_at(t)
    ours = hover_command(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, 0.015, 1.25, cflib_ccw_sign=-1)
    assert ours.yawrate_deg_s == pytest.approx(original_yawrate_cw * 1.25)
    assert ours.vy_m_s == pytest.approx(original_yvel)


def test_manual_primitives():
    assert set(KEY_BINDINGS) == set("wadgcq")
    left = manual_primitive("left", 10.0, 0.5, 0.7, 1.0, 1.0)
    assert left.setpoint_at(10.0).yaw_rate_rad_s == pytest.approx(0.0)
    assert left.setpoint_at(10.5).yaw_rate_rad_s == pytest.approx(0.7)
    assert manual_primitive("right", 0, 0.5, 0.7, 1.0, 1.0).setpoint_at(0.5).yaw_rate_rad_s == pytest.approx(-0.7)
    assert manual_primitive("straight", 0, 0.5, 0.7, 1.0, 1.0).setpoint_at(0.5).yaw_rate_rad_s == 0.0
    assert left.active(10.99) and not left.active(11.0)
    with pytest.raises(ValueError, match="unknown manual primitive"):
        manual_primitive("up", 0, 0.5, 0.7, 1.0, 1.0)


def test_state_history_interpolates_at_capture_time():
    h = StateHistory()
    assert h.T_world_body_at(0.0) is None
    h.add(StateSample(1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    h.add(StateSample(2.0, 1.0, 0.0, 1.0, 0.0, 0.0, 90.0))
    mid = h.T_world_body_at(1.5)
    np.testing.assert_allclose(mid[:3, 3], [0.5, 0.0, 1.0])
    np.testing.assert_allclose(mid[:3, :3], crazyflie_state_to_T_world_body(0, 0, 0, 0, 0, 45.0)[:3, :3], atol=1e-12)
    np.testing.assert_allclose(h.T_world_body_at(5.0), crazyflie_state_to_T_world_body(1, 0, 1, 0, 0, 90.0))
    np.testing.assert_allclose(h.T_world_body_at(0.0)[:3, 3], [0, 0, 1])


def test_params_defaults_are_the_paper_hardware_and_bad_values_are_named():
    p = CrazyflieParams()
    assert p.uri == "radio://0/80/2M/E7E7E7E7E7" and p.height_m == 1.0
    assert (p.yvel_gain, p.yawrate_gain) == (0.015, 1.25)
    assert (p.manual_speed_m_s, p.manual_yaw_rate_rad_s, p.manual_duration_s) == (0.5, 0.7, 1.0)
    assert p.setpoint_rate_hz >= 10
    with pytest.raises(ValidationError, match="not a Crazyflie URI"):
        CrazyflieParams(uri="E7E7E7E7E7")
    with pytest.raises(ValidationError, match="must be below"):
        CrazyflieParams(geofence_min_m=[0, 0, 0], geofence_max_m=[-1, 1, 2])
    with pytest.raises(ValidationError, match="outside the geofence z range"):
        CrazyflieParams(height_m=2.5)
    with pytest.raises(ValidationError, match="greater than or equal to 10"):
        CrazyflieParams(setpoint_rate_hz=5)
    with pytest.raises(ValidationError, match="Extra inputs"):
        CrazyflieParams(flyy=True)
    assert CrazyflieParams(camera_source="2").resolved_camera_source(Path("/x")) == 2
    assert CrazyflieParams(camera_source="v.avi").resolved_camera_source(Path("/x")) == "/x/v.avi"
    assert CrazyflieParams(camera_source="rtsp://h/s").resolved_camera_source(Path("/x")) == "rtsp://h/s"


def test_crazyflie_state_to_mononav_pose_matches_dataset_readme():
    # README: position (-y, -z, x) and rotation M R M^T, R from Euler 'xyz' (roll, -pitch, yaw).
    x, y, z, roll, pitch, yaw = 1.5, -0.4, 1.0, 3.0, -5.0, 40.0
    pose = crazyflie_state_to_mononav_pose(x, y, z, roll, pitch, yaw)
    R = Rotation.from_euler("xyz", [roll, -pitch, yaw], degrees=True).as_matrix()
    assert np.allclose(pose[:3, 3], [-y, -z, x])
    assert np.allclose(pose[:3, :3], M @ R @ M.T)
