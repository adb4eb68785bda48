"""MAVLink's frame conventions and the conversions into ours (docs/mavlink.md, "Frames").

MAVLink (common.xml, MAV_FRAME): the autopilot's local frame is NED (x north, y east, z down)
around its EKF origin; the body frame is FRD (x forward, y right, z down); ATTITUDE's roll,
pitch, yaw are Z-Y-X Euler angles of FRD in NED (yaw from north, clockwise seen from above);
ODOMETRY's quaternion (w, x, y, z) rotates FRD into NED.

Ours (docs/conventions.md): the world is z up with its origin at the takeoff spot and x along
the takeoff heading (y left); the body is FLU. So

    T_world_body_flu = T_world_ned @ T_ned_frd @ T_FRD_FLU

with ``T_world_ned`` fixed once, from the pose on the ground before takeoff
(:func:`T_world_ned_at_takeoff`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from mononav_core.geometry import invert, make_transform

__all__ = ["R_FRD_FLU", "T_FRD_FLU", "T_ned_frd_from_euler", "T_ned_frd_from_quaternion", "T_world_ned_at_takeoff",
           "ned_to_world_vector", "body_flu_velocity", "flu_to_frd_vector", "ccw_to_ned_yaw_rate", "yaw_ned_of"]

# Body FLU -> FRD differ by a half turn about x: (x, y, z)_frd = (x, -y, -z)_flu.
R_FRD_FLU = np.diag([1.0, -1.0, -1.0])
T_FRD_FLU = make_transform(R_FRD_FLU)


def T_ned_frd_from_euler(north_m: float, east_m: float, down_m: float,
                         roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body FRD -> local NED from LOCAL_POSITION_NED (x, y, z) and ATTITUDE (roll, pitch, yaw)."""
    R = Rotation.from_euler("ZYX", [yaw_rad, pitch_rad, roll_rad]).as_matrix()
    return make_transform(R, (north_m, east_m, down_m))


def T_ned_frd_from_quaternion(north_m: float, east_m: float, down_m: float, q_wxyz) -> np.ndarray:
    """Body FRD -> local NED from ODOMETRY's position and quaternion q = (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    R = Rotation.from_quat([x, y, z, w]).as_matrix()  # scipy takes (x, y, z, w)
    return make_transform(R, (north_m, east_m, down_m))


def yaw_ned_of(T_ned_frd: np.ndarray) -> float:
    """Heading of the body's forward axis in NED (rad, from north, clockwise seen from above)."""
    forward = T_ned_frd[:3, 0]
    return math.atan2(forward[1], forward[0])


def T_world_ned_at_takeoff(T_ned_frd_ground: np.ndarray) -> np.ndarray:
    """Our world from the body pose on the ground: origin there, x along its heading, z up.

    Only the heading is taken from the attitude (a vehicle parked on a slope still defines a
    level world)."""
    psi = yaw_ned_of(T_ned_frd_ground)
    # World axes in NED: x = heading, y = left of it (90 deg counter-clockwise = -90 in NED), z = up.
    c, s = math.cos(psi), math.sin(psi)
    R_ned_world = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    T_ned_world = make_transform(R_ned_world, T_ned_frd_ground[:3, 3])
    return invert(T_ned_world)


def ned_to_world_vector(T_world_ned: np.ndarray, v_ned) -> np.ndarray:
    """A free vector (velocity) in NED, in world coordinates."""
    return T_world_ned[:3, :3] @ np.asarray(v_ned, dtype=np.float64)


def body_flu_velocity(T_world_body_flu: np.ndarray, v_world) -> np.ndarray:
    """A world velocity in the body FLU frame."""
    return T_world_body_flu[:3, :3].T @ np.asarray(v_world, dtype=np.float64)


def flu_to_frd_vector(v_flu) -> np.ndarray:
    """A body FLU vector (forward, left, up) in FRD (forward, right, down)."""
    return R_FRD_FLU @ np.asarray(v_flu, dtype=np.float64)


def ccw_to_ned_yaw_rate(yaw_rate_ccw_rad_s: float) -> float:
    """Our yaw rate (counter-clockwise seen from above, about z up) as MAVLink's (about z down)."""
    return -float(yaw_rate_ccw_rad_s)
