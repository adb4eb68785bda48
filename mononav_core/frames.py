"""The one module for foreign frame conventions.

Our frames (docs/conventions.md):
- ``world``: right-handed, z up, x along the start heading, y left.
- ``body``: FLU (forward, left, up).
- ``camera``: optical RDF (right, down, forward), as OpenCV.

Foreign frames handled here (a robot's own conventions live in its plugin, e.g.
``mononav_vehicles.crazyflie.frames``):
- the MonoNav dataset world: Open3D/OpenCV style RDF (x right, y down, z forward), whose
  pose files map camera (RDF) points into that world. Facts from
  shared/datasets/mononav-demo-hallway/README.md: position (-y, -z, x) and rotation
  M R M^T with M = [[0,-1,0],[0,0,-1],[1,0,0]].
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .geometry import invert, make_transform

__all__ = ["M_RDF_FROM_FLU", "R_BODY_CAMERA_FORWARD", "T_BODY_CAMERA_FORWARD", "T_WORLD_MONONAV_WORLD", "camera_mount",
           "mononav_pose_to_T_world_camera", "T_world_camera_to_mononav_pose"]

# p_rdf = M_RDF_FROM_FLU @ p_flu  (x_rdf = -y_flu, y_rdf = -z_flu, z_rdf = x_flu)
M_RDF_FROM_FLU = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# A forward-looking camera on a FLU body: camera z (forward) = body x, camera x (right) =
# body -y, camera y (down) = body -z.
R_BODY_CAMERA_FORWARD = M_RDF_FROM_FLU.T
T_BODY_CAMERA_FORWARD = make_transform(R_BODY_CAMERA_FORWARD)

# T_world_monoworld: takes points of the MonoNav dataset RDF world into our FLU world.
T_WORLD_MONONAV_WORLD = make_transform(M_RDF_FROM_FLU.T)


def camera_mount(pitch_down_rad: float = 0.0, translation_body_m: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """T_body_camera of a forward camera tilted down by ``pitch_down_rad``."""
    # Pitching the nose down is a positive rotation about body y (FLU).
    from .geometry import rotation_y

    return make_transform(rotation_y(pitch_down_rad) @ R_BODY_CAMERA_FORWARD, translation_body_m)


def mononav_pose_to_T_world_camera(pose_rdf: np.ndarray) -> np.ndarray:
    """A MonoNav dataset pose (camera RDF -> RDF world) as our T_world_camera (camera -> FLU world)."""
    return T_WORLD_MONONAV_WORLD @ np.asarray(pose_rdf, dtype=np.float64)


def T_world_camera_to_mononav_pose(T_world_camera: np.ndarray) -> np.ndarray:
    """Inverse of :func:`mononav_pose_to_T_world_camera`."""
    return invert(T_WORLD_MONONAV_WORLD) @ np.asarray(T_world_camera, dtype=np.float64)
