"""SE(3) helpers and the foreign-frame conversions (facts from the demo dataset README)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mononav_core import frames
from mononav_core.geometry import check_rigid, invert, is_rigid, make_transform, pose_2d, rotation_z, transform_points, yaw_of

M = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], dtype=float)


def test_invert_and_transform_points():
    T = make_transform(Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix(), [1, 2, 3])
    p = np.random.default_rng(0).normal(size=(5, 3))
    assert np.allclose(transform_points(invert(T), transform_points(T, p)), p)
    assert np.allclose(invert(T) @ T, np.eye(4))


def test_rigid_checks_reject_bad_matrices():
    assert is_rigid(pose_2d(1, 2, 3, 0.5))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    assert not is_rigid(bad)
    with pytest.raises(ValueError, match="NaN"):
        check_rigid(np.full((4, 4), np.nan), "pose")
    with pytest.raises(ValueError, match="4x4"):
        check_rigid(np.eye(3), "pose")
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    assert not is_rigid(mirror)


def test_yaw_of_pose():
    assert yaw_of(pose_2d(0, 0, 0, 0.7)) == pytest.approx(0.7)


def test_forward_camera_axes_in_body():
    R = frames.R_BODY_CAMERA_FORWARD
    assert np.allclose(R @ [0, 0, 1], [1, 0, 0])  # optical axis = body forward
    assert np.allclose(R @ [1, 0, 0], [0, -1, 0])  # image right = body right (-left)
    assert np.allclose(R @ [0, 1, 0], [0, 0, -1])  # image down = body down


def test_mononav_pose_round_trip_and_height():
    T_world_camera = pose_2d(2.0, 1.0, 1.07, 0.3) @ frames.T_BODY_CAMERA_FORWARD
    pose = frames.T_world_camera_to_mononav_pose(T_world_camera)
    assert pose[1, 3] == pytest.approx(-1.07)  # RDF world: height is -y
    assert np.allclose(frames.mononav_pose_to_T_world_camera(pose), T_world_camera)


def test_camera_mount_pitch_down_looks_below_horizon():
    T = frames.camera_mount(pitch_down_rad=np.radians(20))
    axis_body = T[:3, :3] @ [0, 0, 1]
    assert axis_body[2] < 0 and axis_body[0] > 0
