"""Camera retargeting: undistort and re-project vehicle frames into the depth estimator's camera.

The paper's pre-processing: fish-eye frames are undistorted and re-projected to the
intrinsics the depth network was trained on (Kinect/PrimeSense for ZoeD_N). Remap tables are
computed once per (source, target, view) and applied with ``cv2.remap`` per frame.

Several *virtual views* may be cut from one frame: each has exactly the target intrinsics but
is rotated (``T_camera_view``), so the model always sees the camera it was trained on while
the union of views keeps more of the fish-eye field of view. (One wider canvas at the same
focal length would not do: the model's internal resize changes the apparent focal length.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np

from .camera import CameraModel, PinholeCamera
from .geometry import make_transform, rotation_x, rotation_y
from .types import Frame, View

_INTERPOLATION = {"linear": cv2.INTER_LINEAR, "nearest": cv2.INTER_NEAREST, "area": cv2.INTER_LINEAR}


def view_rotation(yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """R_camera_view of a virtual view turned ``yaw_deg`` to the left and ``pitch_deg`` up.

    In the optical RDF frame a left turn is a negative rotation about +y (down), and looking
    up is a positive rotation about +x.
    """
    return rotation_y(-np.radians(yaw_deg)) @ rotation_x(np.radians(pitch_deg))


@dataclass(frozen=True)
class RemapTable:
    """Per-view lookup: for each target pixel, the source pixel to sample (fixed-point maps)."""

    map1: np.ndarray
    map2: np.ndarray
    map_x: np.ndarray  # float32 source u per target pixel (NaN outside the source image)
    map_y: np.ndarray
    T_camera_view: np.ndarray

    @property
    def coverage(self) -> float:
        """Fraction of target pixels that see inside the source image."""
        return float(np.mean(np.isfinite(self.map_x)))


def build_remap(source: CameraModel, target: PinholeCamera, R_camera_view: np.ndarray) -> RemapTable:
    rays_view = target.ray_directions().reshape(-1, 3)
    rays_camera = rays_view @ R_camera_view.T
    uv = source.project(rays_camera)
    outside = ~np.isfinite(uv).all(axis=1)
    outside |= (uv[:, 0] < -0.5) | (uv[:, 0] > source.width - 0.5) | (uv[:, 1] < -0.5) | (uv[:, 1] > source.height - 0.5)
    uv[outside] = np.nan
    map_x = uv[:, 0].reshape(target.shape).astype(np.float32)
    map_y = uv[:, 1].reshape(target.shape).astype(np.float32)
    # cv2.remap fills out-of-range coordinates with the border value; -1 is outside.
    mx = np.where(np.isfinite(map_x), map_x, -1.0).astype(np.float32)
    my = np.where(np.isfinite(map_y), map_y, -1.0).astype(np.float32)
    map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    return RemapTable(map1, map2, map_x, map_y, make_transform(R_camera_view))


class Retargeter:
    """Turns a vehicle :class:`Frame` into one :class:`View` per configured virtual view."""

    def __init__(
        self,
        source: CameraModel,
        target: PinholeCamera,
        views_yaw_deg: Sequence[float] = (0.0,),
        pitch_deg: float = 0.0,
        interpolation: str = "linear",
    ):
        if not isinstance(target, PinholeCamera) or type(target) is not PinholeCamera:
            target = target.pinhole()
        self.source = source
        self.target = target
        self.views_yaw_deg = tuple(float(y) for y in views_yaw_deg)
        self.pitch_deg = float(pitch_deg)
        self._interpolation = _INTERPOLATION[interpolation]
        self.tables = [build_remap(source, target, view_rotation(y, pitch_deg)) for y in self.views_yaw_deg]

    def remap(self, image: np.ndarray, view_index: int = 0, interpolation: Optional[int] = None) -> np.ndarray:
        """Resample one source image (any dtype/channels) into view ``view_index``."""
        table = self.tables[view_index]
        flags = self._interpolation if interpolation is None else interpolation
        return cv2.remap(image, table.map1, table.map2, flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def remap_depth(self, depth_source_m: np.ndarray, view_index: int = 0) -> np.ndarray:
        """Ground-truth z-depth of the source camera -> z-depth in view ``view_index``.

        Nearest-neighbour sampling (no blending across depth edges); the source z-depth is
        lifted to 3D along its pixel ray and re-measured along the rotated view's optical axis.
        """
        rays = self.source.ray_directions()
        with np.errstate(invalid="ignore", divide="ignore"):
            points = rays * (depth_source_m / rays[..., 2])[..., None]
        points = np.where(np.isfinite(points), points, np.nan).astype(np.float32)
        sampled = self.remap(points, view_index, interpolation=cv2.INTER_NEAREST)
        table = self.tables[view_index]
        # cv2.remap writes 0 outside the source image: mark those as no ground truth.
        outside = ~np.isfinite(table.map_x)
        z_view = sampled @ table.T_camera_view[:3, 2].astype(np.float32)
        z_view[outside | ~(z_view > 0)] = np.nan
        return z_view.astype(np.float32)

    def views(self, frame: Frame) -> list[View]:
        img = frame.image
        if img.shape[:2] != self.source.shape:
            raise ValueError(
                f"frame {frame.index}: image of shape {img.shape[:2]} does not match the camera {self.source.shape}"
            )
        out = []
        for i, table in enumerate(self.tables):
            out.append(
                View(
                    image=self.remap(img, i),
                    camera=self.target,
                    T_world_camera=frame.T_world_camera @ table.T_camera_view,
                    timestamp_s=frame.timestamp_s,
                    T_camera_view=table.T_camera_view,
                    view_index=i,
                    frame_index=frame.index,
                )
            )
        return out

    def field_of_view_report(self) -> dict:
        """Field of view kept by this setting, against the source camera's own."""
        h, v = self.target.field_of_view_deg()
        yaws = self.views_yaw_deg
        union_h = (max(yaws) - min(yaws)) + h if len(yaws) > 1 else h
        # Share of the source image that some view samples (distinct source pixels hit).
        hit = np.zeros(self.source.shape, dtype=bool)
        for t in self.tables:
            ok = np.isfinite(t.map_x)
            u = np.clip(np.round(t.map_x[ok]).astype(int), 0, self.source.width - 1)
            w = np.clip(np.round(t.map_y[ok]).astype(int), 0, self.source.height - 1)
            hit[w, u] = True
        sh, sv = self.source.field_of_view_deg()
        return {
            "views": len(yaws),
            "view_hfov_deg": round(h, 2),
            "view_vfov_deg": round(v, 2),
            "union_hfov_deg": round(min(union_h, 360.0), 2),
            "source_hfov_deg": round(sh, 2),
            "source_vfov_deg": round(sv, 2),
            "source_pixels_used": round(float(hit.mean()), 4),
            "view_coverage": [round(t.coverage, 4) for t in self.tables],
        }
