"""The Crazyflie's frame conventions (the core keeps only generic ones, mononav_core.frames).

- cflib's state estimate: FLU world, roll/pitch/yaw in degrees, with ``stabilizer.pitch`` of
  the opposite sign of a right-handed FLU rotation (the original MonoNav code negated it).
- The original's pose files: the MonoNav dataset RDF world (mononav_core.frames converts it).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mononav_core.frames import T_BODY_CAMERA_FORWARD, T_world_camera_to_mononav_pose
from mononav_core.geometry import make_transform

__all__ = ["crazyflie_state_to_T_world_body", "crazyflie_state_to_mononav_pose"]


def crazyflie_state_to_T_world_body(x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """T_world_body from a Crazyflie state estimate (stateEstimate.x/y/z, stabilizer.roll/pitch/yaw).

    cflib reports pitch with the opposite sign of a right-handed FLU rotation, hence -pitch.
    """
    R = Rotation.from_euler("xyz", [roll_deg, -pitch_deg, yaw_deg], degrees=True).as_matrix()
    return make_transform(R, (x_m, y_m, z_m))


def crazyflie_state_to_mononav_pose(x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """The original MonoNav pose-file matrix for a Crazyflie state, camera looking forward."""
    T_world_body = crazyflie_state_to_T_world_body(x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg)
    return T_world_camera_to_mononav_pose(T_world_body @ T_BODY_CAMERA_FORWARD)
