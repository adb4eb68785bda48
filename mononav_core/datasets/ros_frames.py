"""ROS frame conventions and how they map onto ours (the ROS counterpart of ``mononav_core.frames``).

Facts from ROS REP 103 ("Standard Units of Measure and Coordinate Conventions") and REP 105
("Coordinate Frames for Mobile Platforms"):
- body frames (``base_link``) are FLU: x forward, y left, z up. That is our ``body``:
  :data:`T_BODY_ROS_BODY` is the identity, named so that the conversion is visible.
- frames with the suffix ``_optical`` (``camera_color_optical_frame``, the frame_id of a camera's
  images and CameraInfo) are x right, y down, z forward. That is our ``camera`` (optical RDF):
  :data:`T_CAMERA_ROS_OPTICAL` is the identity.
- world-fixed frames (``map``, ``odom``) are ENU-like and z up; ``odom`` starts where the robot
  started, ``map`` anywhere. Ours is z up with x along the start heading: :func:`T_world_ros_world`
  re-anchors a ROS world on the first body pose (yaw and horizontal position removed, height kept),
  or keeps it as is.
- geometry_msgs quaternions are (x, y, z, w); a ``Pose`` of frame C in header frame P is
  T_P_C (takes points in C to P), the same reading as a TF transform parent -> child.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..geometry import invert, make_transform, rotation_z, yaw_of

__all__ = ["T_BODY_ROS_BODY", "T_CAMERA_ROS_OPTICAL", "ROS_WORLD_MODES", "quaternion_xyzw_to_matrix",
           "matrix_to_quaternion_xyzw", "transform_from_ros", "ros_pose_to_matrix", "T_world_ros_world"]

T_BODY_ROS_BODY = np.eye(4)  # REP 103 base_link is FLU, as our body
T_CAMERA_ROS_OPTICAL = np.eye(4)  # REP 103 *_optical frames are RDF, as our camera
ROS_WORLD_MODES = ("first_pose", "ros")


def quaternion_xyzw_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3x3 rotation of a geometry_msgs/Quaternion; InputError-free: callers check the norm."""
    q = np.array([x, y, z, w], dtype=np.float64)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion (x y z w) {q.tolist()} has no rotation (norm {n:g})")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix, w >= 0."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(R, dtype=np.float64)[:3, :3]).as_quat()  # scipy: (x, y, z, w)
    return -q if q[3] < 0 else q


def transform_from_ros(translation: Any, rotation: Any) -> np.ndarray:
    """T_parent_child of a geometry_msgs/Transform (``translation`` Vector3, ``rotation`` Quaternion)."""
    R = quaternion_xyzw_to_matrix(rotation.x, rotation.y, rotation.z, rotation.w)
    return make_transform(R, [translation.x, translation.y, translation.z])


def ros_pose_to_matrix(pose: Any) -> np.ndarray:
    """T_header_frame of a geometry_msgs/Pose (``position`` Point, ``orientation`` Quaternion)."""
    return transform_from_ros(pose.position, pose.orientation)


def T_world_ros_world(T_ros_world_body0: np.ndarray, mode: str = "first_pose") -> np.ndarray:
    """Our world from a ROS world frame (``map`` / ``odom``, z up by REP 103).

    ``first_pose``: origin below/above the first body pose (its x, y; z kept, so heights stay
    heights above the ROS world's origin), x along its heading (yaw only: roll and pitch of the
    first pose do not tilt the world). ``ros``: the ROS world unchanged.
    """
    if mode == "ros":
        return np.eye(4)
    if mode != "first_pose":
        raise ValueError(f"world must be one of {ROS_WORLD_MODES}, got {mode!r}")
    T0 = np.asarray(T_ros_world_body0, dtype=np.float64)
    anchor = make_transform(rotation_z(yaw_of(T0)), [T0[0, 3], T0[1, 3], 0.0])
    return invert(anchor)
