"""SE(3) helpers on 4x4 float64 numpy matrices.

Convention: ``T_a_b`` takes points expressed in frame b into frame a
(``p_a = T_a_b @ p_b``); see docs/conventions.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["RIGID_TOLERANCE", "make_transform", "invert", "transform_points", "rotation_x", "rotation_y",
           "rotation_z", "pose_2d", "yaw_of", "is_rigid", "check_rigid"]

RIGID_TOLERANCE = 1e-5


def make_transform(rotation: np.ndarray | None = None, translation: ArrayLike | None = None) -> np.ndarray:
    """4x4 transform from a 3x3 rotation and a 3-vector translation (both optional)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = np.asarray(rotation, dtype=np.float64)
    if translation is not None:
        T[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (uses R^T, not a general matrix inverse)."""
    R = T[:3, :3]
    t = T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T to an (N, 3) array of points; returns (N, 3)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ T[:3, :3].T + T[:3, 3]


def rotation_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rotation_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rotation_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def pose_2d(x_m: float, y_m: float, z_m: float, yaw_rad: float) -> np.ndarray:
    """T_world_body of a level vehicle at (x, y, z) heading yaw (about world z)."""
    return make_transform(rotation_z(yaw_rad), (x_m, y_m, z_m))


def yaw_of(T: np.ndarray) -> float:
    """Heading (rad) of the x axis of T projected on the world xy plane."""
    return float(np.arctan2(T[1, 0], T[0, 0]))


def is_rigid(T: ArrayLike, tolerance: float = RIGID_TOLERANCE) -> bool:
    """True when T is a finite 4x4 proper rigid transform."""
    T = np.asarray(T)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=tolerance):
        return False
    R = T[:3, :3]
    return bool(np.allclose(R.T @ R, np.eye(3), atol=tolerance) and abs(np.linalg.det(R) - 1.0) < tolerance)


def check_rigid(T: ArrayLike, name: str = "transform") -> np.ndarray:
    """Return T as float64 or raise ValueError saying why it is not a rigid transform."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} contains NaN or inf")
    if not is_rigid(T):
        raise ValueError(f"{name} is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    return T
