"""Validation of what ``integrate`` receives, done before any map state is touched."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from mononav_core.camera import PinholeCamera
from mononav_core.geometry import check_rigid
from mononav_core.types import DepthImage


@dataclass(frozen=True)
class CheckedFrame:
    """A frame that passed validation.

    ``depth_m``: HxW float32 copy where every unusable pixel (NaN, inf, <= 0, beyond
    ``depth_max_m``) is 0, the "no measurement" value Open3D also uses.
    """

    depth_m: np.ndarray
    camera: PinholeCamera
    T_world_camera: np.ndarray
    color: Optional[np.ndarray]

    @property
    def valid(self) -> np.ndarray:
        return self.depth_m > 0


def check_frame(depth: DepthImage, T_world_camera, color, depth_max_m: float) -> CheckedFrame:
    """Raise ValueError naming the problem, or return the cleaned frame."""
    if not isinstance(depth, DepthImage):
        raise ValueError(f"integrate: depth must be a DepthImage, got {type(depth).__name__}")
    camera = depth.camera
    if not isinstance(camera, PinholeCamera) or np.any(getattr(camera, "distortion", np.zeros(1)) != 0):
        raise ValueError(
            f"integrate: depth camera must be an undistorted pinhole camera, got model {getattr(camera, 'model', camera)!r}"
        )
    d = depth.depth_m
    if not isinstance(d, np.ndarray) or d.ndim != 2:
        raise ValueError("integrate: depth.depth_m must be a 2-D array")
    if d.shape != camera.shape:
        raise ValueError(
            f"integrate: depth image is {d.shape[1]}x{d.shape[0]} but its camera is {camera.width}x{camera.height}"
        )
    T = check_rigid(T_world_camera, "integrate: T_world_camera")
    if color is not None:
        color = np.asarray(color)
        if color.shape != d.shape + (3,) or color.dtype != np.uint8:
            raise ValueError(
                f"integrate: color must be an HxWx3 uint8 image matching the depth {d.shape}, "
                f"got {color.dtype} {color.shape}"
            )
    with np.errstate(invalid="ignore"):
        usable = np.isfinite(d) & (d > 0) & (d <= depth_max_m)
    clean = np.where(usable, d, 0.0).astype(np.float32)
    return CheckedFrame(clean, camera.pinhole(), T, color)


def check_points(points_world_m, what: str) -> np.ndarray:
    """(N, 3) finite float64 points or ValueError."""
    p = np.asarray(points_world_m, dtype=np.float64)
    if p.ndim == 1 and p.shape == (3,):
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what}: points must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what}: points contain NaN or inf")
    return p
