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
from typing import Any, Optional, Sequence

import cv2
import numpy as np

from .camera import CameraModel, FisheyeCamera, PinholeCamera
from .geometry import make_transform, rotation_x, rotation_y
from .types import DepthImage, Frame, View

__all__ = ["view_rotation", "RemapTable", "build_remap", "Retargeter"]

# cv2.remap has no area filter; "area" is accepted for configs and samples bilinearly.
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


def _imageable(source: CameraModel, rays_camera: np.ndarray) -> np.ndarray:
    """Rays the source model can image (its ``project`` is finite there): in front of the camera
    and inside the radius where the distortion stays one-to-one."""
    x, y, z = rays_camera[:, 0], rays_camera[:, 1], rays_camera[:, 2]
    if source.model == "fisheye":
        assert isinstance(source, FisheyeCamera)  # the model names its class (camera.MODEL_CLASSES)
        theta = np.arctan2(np.hypot(x, y), z)
        return theta < min(source._theta_limit, np.pi / 2 + 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = (x * x + y * y) / (z * z)
    return (z > 1e-9) & (r2 <= source._normalized_limit() ** 2)


def build_remap(source: CameraModel, target: PinholeCamera, R_camera_view: np.ndarray) -> RemapTable:
    """Where each target pixel of the view rotated by ``R_camera_view`` samples the source image.

    The lookup is OpenCV's own (``cv2.initUndistortRectifyMap``, ``cv2.fisheye.initUndistortRectifyMap``
    for the fisheye model; its ``R`` takes source-camera rays into the view, so ``R_camera_view.T``).
    The masks stay ours: pixels whose ray the model cannot image (behind the camera, past the
    fold-over radius) or that land outside the source image are NaN in ``map_x``/``map_y``.
    OpenCV cannot represent rays at or behind the image plane; a fisheye sees some of those
    (theta up to 90 deg and more), and they are projected with the camera model instead.
    """
    rays_view = target.ray_directions().reshape(-1, 3)
    rays_camera = rays_view @ R_camera_view.T
    size = (target.width, target.height)
    R = np.ascontiguousarray(R_camera_view.T, dtype=np.float64)
    K_new = target.K.astype(np.float64)
    if source.model == "fisheye":
        assert isinstance(source, FisheyeCamera)  # the model names its class (camera.MODEL_CLASSES)
        mx, my = cv2.fisheye.initUndistortRectifyMap(source.K, source.distortion, R, K_new, size, cv2.CV_32FC1)
    else:
        dist = getattr(source, "distortion", np.zeros(5))
        mx, my = cv2.initUndistortRectifyMap(source.K, dist, R, K_new, size, cv2.CV_32FC1)
    uv = np.stack([mx.ravel(), my.ravel()], axis=1).astype(np.float64)
    ok = _imageable(source, rays_camera)
    behind = ok & (rays_camera[:, 2] <= 1e-9)
    if behind.any():
        uv[behind] = source.project(rays_camera[behind])
    outside = ~ok | ~np.isfinite(uv).all(axis=1)
    outside |= (uv[:, 0] < -0.5) | (uv[:, 0] > source.width - 0.5) | (uv[:, 1] < -0.5) | (uv[:, 1] > source.height - 0.5)
    uv[outside] = np.nan
    map_x = uv[:, 0].reshape(target.shape).astype(np.float32)
    map_y = uv[:, 1].reshape(target.shape).astype(np.float32)
    # cv2.remap fills out-of-range coordinates with the border value; -1 is outside.
    mx = np.where(np.isfinite(map_x), map_x, -1.0).astype(np.float32)
    my = np.where(np.isfinite(map_y), map_y, -1.0).astype(np.float32)
    map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    return RemapTable(map1, map2, map_x, map_y, make_transform(R_camera_view))


def _union_length(intervals: list[tuple[float, float]]) -> float:
    """Total length covered by closed intervals (overlaps counted once)."""
    total, end = 0.0, -np.inf
    for lo, hi in sorted(intervals):
        if hi <= end:
            continue
        total += hi - max(lo, end)
        end = hi
    return total


class Retargeter:
    """Turns a vehicle :class:`Frame` into one :class:`View` per configured virtual view.

    ``tables[i]`` holds view ``i``'s remap table; target pixels whose ray leaves the source
    image are black in the view and ``valid_mask(i)`` is False there: depth estimated on them
    is not a measurement (``mask_uncovered`` sets it to NaN).

    A frame whose image size differs from the source camera's is resampled as the original
    did (camera matrix scaled to the image size, distortion coefficients unchanged); those
    tables are built once per size.
    """

    def __init__(
        self,
        source: CameraModel,
        target: PinholeCamera,
        views_yaw_deg: Sequence[float] = (0.0,),
        pitch_deg: float = 0.0,
        interpolation: str = "linear",
    ) -> None:
        if type(target) is not PinholeCamera:
            target = target.pinhole()
        if interpolation not in _INTERPOLATION:
            raise ValueError(f"interpolation {interpolation!r}: expected one of {sorted(_INTERPOLATION)}")
        views_yaw_deg = tuple(float(y) for y in views_yaw_deg)
        if not views_yaw_deg:
            raise ValueError("views_yaw_deg: expected at least one view yaw")
        if not all(np.isfinite(views_yaw_deg)) or not np.isfinite(pitch_deg):
            raise ValueError(f"view angles must be finite, got yaws {views_yaw_deg} and pitch {pitch_deg}")
        self.source = source
        self.target = target
        self.views_yaw_deg = views_yaw_deg
        self.pitch_deg = float(pitch_deg)
        self._interpolation = _INTERPOLATION[interpolation]
        self.tables = self._build(source)
        self._tables_by_shape = {source.shape: self.tables}

    def _build(self, source: CameraModel) -> list[RemapTable]:
        return [build_remap(source, self.target, view_rotation(y, self.pitch_deg)) for y in self.views_yaw_deg]

    def _tables_for(self, shape: tuple[int, int]) -> list[RemapTable]:
        tables = self._tables_by_shape.get(shape)
        if tables is None:
            tables = self._build(self.source.scaled(shape[1], shape[0]))
            self._tables_by_shape[shape] = tables
        return tables

    def remap(self, image: np.ndarray, view_index: int = 0, interpolation: Optional[int] = None) -> np.ndarray:
        """Resample one source image (any dtype/channels) into view ``view_index``."""
        table = self._tables_for(tuple(image.shape[:2]))[view_index]
        flags = self._interpolation if interpolation is None else interpolation
        return cv2.remap(image, table.map1, table.map2, flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def valid_mask(self, view_index: int = 0) -> np.ndarray:
        """HxW bool of view ``view_index``: True where the view sees inside the source image."""
        return np.isfinite(self.tables[view_index].map_x)

    def mask_uncovered(self, depth: DepthImage, view_index: int = 0) -> DepthImage:
        """``depth`` with NaN wherever view ``view_index`` saw no source pixel (black fill)."""
        mask = self.valid_mask(view_index)
        if mask.all():
            return depth
        if depth.depth_m.shape != mask.shape:
            raise ValueError(f"depth of shape {depth.depth_m.shape} does not match view {view_index} of shape {mask.shape}")
        out = depth.depth_m.copy()
        out[~mask] = np.nan
        return DepthImage(out, depth.camera)

    def remap_depth(self, depth_source_m: np.ndarray, view_index: int = 0) -> np.ndarray:
        """Ground-truth z-depth of the source camera -> z-depth in view ``view_index``.

        Nearest-neighbour sampling (no blending across depth edges); the source z-depth is
        lifted to 3D along its pixel ray and re-measured along the rotated view's optical axis.
        """
        depth_source_m = np.asarray(depth_source_m)
        if depth_source_m.shape != self.source.shape:
            raise ValueError(f"source depth of shape {depth_source_m.shape} does not match the camera {self.source.shape}")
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
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(
                f"frame {frame.index}: expected an HxWx3 uint8 RGB image, got "
                f"{getattr(img, 'dtype', type(img).__name__)} of shape {getattr(img, 'shape', '?')}"
            )
        tables = self._tables_for(tuple(img.shape[:2]))
        out = []
        for i, table in enumerate(tables):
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

    def field_of_view_report(self) -> dict[str, Any]:
        """Field of view kept by this setting, against the source camera's own.

        Angles are measured on the horizon (the view's centre row) and the centre column, in
        the physical camera's frame, counting only pixels that see inside the source image; the
        union counts overlapping views once.
        """
        intervals = []
        per_view = []
        for table in self.tables:
            R = table.T_camera_view[:3, :3]
            rays = self.target.ray_directions()
            row = self.target.height // 2
            col = self.target.width // 2
            ok_row = np.isfinite(table.map_x[row])
            ok_col = np.isfinite(table.map_x[:, col])
            r_row = rays[row][ok_row] @ R.T
            r_col = rays[:, col][ok_col] @ R.T
            az = np.degrees(np.arctan2(r_row[:, 0], r_row[:, 2]))
            el = np.degrees(np.arctan2(r_col[:, 1], np.hypot(r_col[:, 0], r_col[:, 2])))
            h_kept = float(np.ptp(az)) if len(az) > 1 else 0.0
            v_kept = float(np.ptp(el)) if len(el) > 1 else 0.0
            if len(az) > 1:
                intervals.append((float(az.min()), float(az.max())))
            per_view.append((h_kept, v_kept))
        h, v = self.target.field_of_view_deg()
        hit = np.zeros(self.source.shape, dtype=bool)
        for t in self.tables:
            ok = np.isfinite(t.map_x)
            u = np.clip(np.round(t.map_x[ok]).astype(int), 0, self.source.width - 1)
            w = np.clip(np.round(t.map_y[ok]).astype(int), 0, self.source.height - 1)
            hit[w, u] = True
        sh, sv = self.source.field_of_view_deg()
        return {
            "views": len(self.views_yaw_deg),
            "views_yaw_deg": list(self.views_yaw_deg),
            "view_hfov_deg": round(h, 2),
            "view_vfov_deg": round(v, 2),
            "kept_hfov_deg": [round(a, 2) for a, _ in per_view],
            "kept_vfov_deg": [round(b, 2) for _, b in per_view],
            "union_hfov_deg": round(_union_length(intervals), 2),
            "source_hfov_deg": round(sh, 2),
            "source_vfov_deg": round(sv, 2),
            "source_pixels_used": round(float(hit.mean()), 4),
            "view_coverage": [round(t.coverage, 4) for t in self.tables],
        }
