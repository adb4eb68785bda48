"""Camera models: pinhole, OpenCV radial-tangential (k1 k2 p1 p2 k3), OpenCV fisheye (equidistant).

Pixel convention (OpenCV): integer pixel coordinates are pixel centres, so the centre of a
640x480 image is (319.5, 239.5). Points are in the optical camera frame (RDF: x right,
y down, z forward). ``unproject`` returns unit rays; ``project`` returns NaN pixels for
points the model cannot image (behind the camera, or past the radius where the distortion
polynomial stops being monotonic and the mapping folds over).

Distortion formulas are OpenCV's documented models (cv::projectPoints, cv::fisheye).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any, ClassVar, Union

import numpy as np

__all__ = ["PinholeCamera", "RadTanCamera", "FisheyeCamera", "CameraModel", "MODEL_CLASSES", "KINECT", "KINECT_HALF",
           "MAX_CAMERA_SIDE_PX", "MAX_CAMERA_PIXELS", "MAX_FOCAL_PX", "MAX_PRINCIPAL_POINT_PX", "MAX_DISTORTION"]


_NEWTON_ITERATIONS = 30

# Plausible cameras (issue 24 N26): a camera beyond these is a typo, and building it would try to
# allocate its per-pixel tables (a 1e6 x 1e6 camera: 24 TB of rays) before anything else fails.
MAX_CAMERA_SIDE_PX = 16384  # 16K; the largest video sensors are 8K (7680 x 4320)
MAX_CAMERA_PIXELS = 50_000_000  # a 48 MP photo sensor (8000 x 6000); its ray table is 1.2 GB
MAX_FOCAL_PX = 1.0e6  # a 16K-wide camera with a 1 degree field of view has fx ~ 0.94e6
MAX_PRINCIPAL_POINT_PX = 1.0e6  # |cx|, |cy| (a calibration loaded at another size may lie off the image)
MAX_DISTORTION = 1.0e4  # |coefficient|; calibrations give |k| < 10, a bad one hundreds


def _check_plausible(camera: Any) -> None:
    """ValueError naming the field and the bound when a camera is beyond any real one."""
    w, h = int(camera.width), int(camera.height)
    value: float
    for key, value in (("width", w), ("height", h)):
        if value > MAX_CAMERA_SIDE_PX:
            raise ValueError(f"{key} {value} px is beyond the bound of {MAX_CAMERA_SIDE_PX} px per side")
    if w * h > MAX_CAMERA_PIXELS:
        raise ValueError(f"width x height = {w} x {h} = {w * h / 1e6:.1f} MP is beyond the bound of "
                         f"{MAX_CAMERA_PIXELS / 1e6:g} MP")
    for key in ("fx", "fy"):
        value = float(getattr(camera, key))
        if not value <= MAX_FOCAL_PX:
            raise ValueError(f"{key} {value:g} px is beyond the bound of {MAX_FOCAL_PX:g} px")
    for key in ("cx", "cy"):
        value = float(getattr(camera, key))
        if not abs(value) <= MAX_PRINCIPAL_POINT_PX:
            raise ValueError(f"{key} {value:g} px is beyond the bound of |{key}| <= {MAX_PRINCIPAL_POINT_PX:g} px")
    for f in fields(camera):
        if f.name.startswith(("k", "p")) and f.name[1:].isdigit():
            value = float(getattr(camera, f.name))
            if not abs(value) <= MAX_DISTORTION:
                raise ValueError(f"{f.name} {value:g} is beyond the bound of |{f.name}| <= {MAX_DISTORTION:g}")


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera of ``width`` x ``height`` pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    model: ClassVar[str] = "pinhole"

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        _check_plausible(self)

    # -- intrinsics -------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the numpy shape of its images."""
        return (self.height, self.width)

    def pinhole(self) -> "PinholeCamera":
        """The same intrinsics without distortion."""
        return PinholeCamera(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def scaled(self, width: int, height: int) -> "PinholeCamera":
        """The same camera resampled to ``width`` x ``height`` (pixel centres preserved)."""
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    def field_of_view_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view through the image centre lines (degrees)."""
        cy, cx = (self.height - 1) / 2.0, (self.width - 1) / 2.0
        ends = np.array([[-0.5, cy], [self.width - 0.5, cy], [cx, -0.5], [cx, self.height - 0.5]])
        rays = self.unproject(ends)
        h = np.degrees(np.arccos(np.clip(rays[0] @ rays[1], -1, 1)))
        v = np.degrees(np.arccos(np.clip(rays[2] @ rays[3], -1, 1)))
        return float(h), float(v)

    # -- distortion (identity for pinhole) ----------------------------------------------------
    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x, y

    def _undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return xd, yd

    def _normalized_limit(self) -> float:
        """Largest normalized radius the model maps one-to-one (inf for no distortion)."""
        return np.inf

    # -- projection -----------------------------------------------------------------------------
    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """(N, 3) points in the camera frame -> (N, 2) pixels (u, v); NaN where not imageable."""
        p = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = p[:, 0] / z
            y = p[:, 1] / z
        bad = ~(z > 1e-9) | (x * x + y * y > self._normalized_limit() ** 2)
        xd, yd = self._distort(np.where(bad, 0.0, x), np.where(bad, 0.0, y))
        uv = np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)
        uv[bad] = np.nan
        return uv

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) unit rays in the camera frame."""
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        x, y = self._undistort(xd, yd)
        rays = np.stack([x, y, np.ones_like(x)], axis=1)
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    @cached_property
    def _rays(self) -> np.ndarray:
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        rays = self.unproject(np.stack([u.ravel(), v.ravel()], axis=1)).reshape(self.height, self.width, 3)
        rays.setflags(write=False)
        return rays

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) unit rays through every pixel centre; computed once per camera and cached."""
        return self._rays

    # -- serialisation --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out = {"model": self.model}
        out.update({f.name: getattr(self, f.name) for f in fields(self)})
        return out


@dataclass(frozen=True)
class RadTanCamera(PinholeCamera):
    """OpenCV's radial-tangential (Brown-Conrady) model with coefficients k1 k2 p1 p2 k3."""

    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    model: ClassVar[str] = "radtan"

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV's coefficient vector (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r2 = x * x + y * y
        radial = 1 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = x * radial + 2 * self.p1 * x * y + self.p2 * (r2 + 2 * x * x)
        yd = y * radial + self.p1 * (r2 + 2 * y * y) + 2 * self.p2 * x * y
        return xd, yd

    @cached_property
    def _limit(self) -> float:
        # Radius where d/dr [r * radial(r)] first reaches zero: past it the image folds back.
        r = np.linspace(0.0, 20.0, 200001)
        r2 = r * r
        slope = 1 + 3 * self.k1 * r2 + 5 * self.k2 * r2**2 + 7 * self.k3 * r2**3
        bad = np.nonzero(slope <= 0.05)[0]
        return float(r[bad[0]]) if len(bad) else np.inf

    def _normalized_limit(self) -> float:
        return self._limit

    def _undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Gauss-Newton on the 2x2 distortion map, starting from the distorted point.
        x, y = xd.copy(), yd.copy()
        k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
        for _ in range(_NEWTON_ITERATIONS):
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2
            fx_, fy_ = self._distort(x, y)
            ex, ey = fx_ - xd, fy_ - yd
            a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x
            b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
            d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x
            det = a * d - b * b
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            x = x - (d * ex - b * ey) / det
            y = y - (a * ey - b * ex) / det
        return x, y


@dataclass(frozen=True)
class FisheyeCamera(PinholeCamera):
    """OpenCV's fisheye (equidistant) model: theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8)."""

    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0
    model: ClassVar[str] = "fisheye"

    @property
    def distortion(self) -> np.ndarray:
        return np.array([self.k1, self.k2, self.k3, self.k4])

    def _theta_d(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        return theta * (1 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    @cached_property
    def _theta_limit(self) -> float:
        theta = np.linspace(0.0, np.pi, 100001)
        t2 = theta * theta
        slope = 1 + 3 * self.k1 * t2 + 5 * self.k2 * t2**2 + 7 * self.k3 * t2**3 + 9 * self.k4 * t2**4
        bad = np.nonzero(slope <= 0.05)[0]
        return float(theta[bad[0]]) if len(bad) else np.pi

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        p = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
        rho = np.hypot(p[:, 0], p[:, 1])
        theta = np.arctan2(rho, p[:, 2])
        bad = theta >= min(self._theta_limit, np.pi / 2 + 1.0)
        scale = np.where(rho > 1e-12, self._theta_d(theta) / np.maximum(rho, 1e-12), 1.0 / np.maximum(p[:, 2], 1e-12))
        uv = np.stack([self.fx * p[:, 0] * scale + self.cx, self.fy * p[:, 1] * scale + self.cy], axis=1)
        uv[bad] = np.nan
        return uv

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        theta_d = np.hypot(xd, yd)
        theta = theta_d.copy()
        for _ in range(_NEWTON_ITERATIONS):
            t2 = theta * theta
            f = self._theta_d(theta) - theta_d
            df = 1 + 3 * self.k1 * t2 + 5 * self.k2 * t2**2 + 7 * self.k3 * t2**3 + 9 * self.k4 * t2**4
            theta = theta - f / np.where(np.abs(df) < 1e-12, 1e-12, df)
        s = np.where(theta_d > 1e-12, np.sin(theta) / np.maximum(theta_d, 1e-12), 1.0)
        rays = np.stack([xd * s, yd * s, np.cos(theta)], axis=1)
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    def field_of_view_deg(self) -> tuple[float, float]:
        return PinholeCamera.field_of_view_deg(self)


CameraModel = Union[PinholeCamera, RadTanCamera, FisheyeCamera]

# Model name (``model`` of ``to_dict``, intrinsics.json's ``Model``) -> its class.
MODEL_CLASSES = {cls.model: cls for cls in (PinholeCamera, RadTanCamera, FisheyeCamera)}

# The Kinect / PrimeSense default intrinsics (NYU Depth v2 was recorded with it; ZoeD_N was
# trained on NYU): 640x480, fx = fy = 525, cx 319.5, cy 239.5.
KINECT = PinholeCamera(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)

# The Kinect camera at half resolution: the same field of view and rays, a quarter of the pixels
# (for CPU-bound runs of estimators that do not need the full image, e.g. the oracle).
KINECT_HALF = KINECT.scaled(320, 240)
