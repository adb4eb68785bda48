"""Camera models: pinhole, OpenCV radial-tangential (k1 k2 p1 p2 k3), OpenCV fisheye (equidistant).

Pixel convention (OpenCV): integer pixel coordinates are pixel centres, so the centre of a
640x480 image is (319.5, 239.5). Points are in the optical camera frame (RDF: x right,
y down, z forward). ``unproject`` returns unit rays; ``project`` returns NaN pixels for
points the model cannot image (behind the camera, or past the radius where the distortion
polynomial stops being monotonic and the mapping folds over).

Distortion formulas are OpenCV's documented models (cv::projectPoints, cv::fisheye).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import ClassVar, Union

import numpy as np

__all__ = ["PinholeCamera", "RadTanCamera", "FisheyeCamera", "CameraModel", "KINECT", "KINECT_HALF",
           "NAMED_CAMERAS", "CAMERA_GROUP", "CameraSpec", "camera_names", "named_camera", "camera_from_spec",
           "camera_from_dict", "load_intrinsics_json", "save_intrinsics_json"]

_NEWTON_ITERATIONS = 30

# Plausible cameras (issue 24 N26): a camera beyond these is a typo, and building it would try to
# allocate its per-pixel tables (a 1e6 x 1e6 camera: 24 TB of rays) before anything else fails.
MAX_CAMERA_SIDE_PX = 16384  # 16K; the largest video sensors are 8K (7680 x 4320)
MAX_CAMERA_PIXELS = 50_000_000  # a 48 MP photo sensor (8000 x 6000); its ray table is 1.2 GB
MAX_FOCAL_PX = 1.0e6  # a 16K-wide camera with a 1 degree field of view has fx ~ 0.94e6
MAX_PRINCIPAL_POINT_PX = 1.0e6  # |cx|, |cy| (a calibration loaded at another size may lie off the image)
MAX_DISTORTION = 1.0e4  # |coefficient|; calibrations give |k| < 10, a bad one hundreds


def _check_plausible(camera) -> None:
    """ValueError naming the field and the bound when a camera is beyond any real one."""
    w, h = int(camera.width), int(camera.height)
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

    def __post_init__(self):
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
    def _distort(self, x: np.ndarray, y: np.ndarray):
        return x, y

    def _undistort(self, xd: np.ndarray, yd: np.ndarray):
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
    def to_dict(self) -> dict:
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

    def _distort(self, x, y):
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

    def _undistort(self, xd, yd):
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

    def _theta_d(self, theta):
        t2 = theta * theta
        return theta * (1 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    @cached_property
    def _theta_limit(self) -> float:
        theta = np.linspace(0.0, np.pi, 100001)
        t2 = theta * theta
        slope = 1 + 3 * self.k1 * t2 + 5 * self.k2 * t2**2 + 7 * self.k3 * t2**3 + 9 * self.k4 * t2**4
        bad = np.nonzero(slope <= 0.05)[0]
        return float(theta[bad[0]]) if len(bad) else np.pi

    def project(self, points_camera):
        p = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
        rho = np.hypot(p[:, 0], p[:, 1])
        theta = np.arctan2(rho, p[:, 2])
        bad = theta >= min(self._theta_limit, np.pi / 2 + 1.0)
        scale = np.where(rho > 1e-12, self._theta_d(theta) / np.maximum(rho, 1e-12), 1.0 / np.maximum(p[:, 2], 1e-12))
        uv = np.stack([self.fx * p[:, 0] * scale + self.cx, self.fy * p[:, 1] * scale + self.cy], axis=1)
        uv[bad] = np.nan
        return uv

    def unproject(self, pixels):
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

    def field_of_view_deg(self):
        return PinholeCamera.field_of_view_deg(self)


CameraModel = Union[PinholeCamera, RadTanCamera, FisheyeCamera]

# The Kinect / PrimeSense default intrinsics (NYU Depth v2 was recorded with it; ZoeD_N was
# trained on NYU): 640x480, fx = fy = 525, cx 319.5, cy 239.5.
KINECT = PinholeCamera(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)

# The Kinect camera at half resolution: the same field of view and rays, a quarter of the pixels
# (for CPU-bound runs of estimators that do not need the full image, e.g. the oracle).
KINECT_HALF = KINECT.scaled(320, 240)

# The generic cameras the core names itself (depth-network input cameras). A robot's own
# calibrated cameras come from its plugin through the entry-point group ``mononav.cameras``
# (name -> a CameraModel instance, or a function returning one).
NAMED_CAMERAS: dict[str, CameraModel] = {"kinect": KINECT, "kinect-320x240": KINECT_HALF}
CAMERA_GROUP = "mononav.cameras"
_MODELS = {cls.model: cls for cls in (PinholeCamera, RadTanCamera, FisheyeCamera)}

# A camera named in a config (one of camera_names()) or given as a mapping (camera_from_dict).
CameraSpec = Union[str, dict]


def _camera_entry_points() -> dict:
    import importlib.metadata as md

    return {ep.name: ep for ep in md.entry_points(group=CAMERA_GROUP)}


def camera_names() -> list[str]:
    """Every named camera: the core's and those plugins contribute (read from metadata only)."""
    return sorted(set(NAMED_CAMERAS) | set(_camera_entry_points()))


def named_camera(name: str) -> CameraModel:
    """The camera called ``name``; ValueError (one line, with the closest name) when unknown."""
    if name in NAMED_CAMERAS:
        return NAMED_CAMERAS[name]
    ep = _camera_entry_points().get(name)
    if ep is None:
        from .suggest import did_you_mean

        raise ValueError(f"unknown camera {name!r}{did_you_mean(name, camera_names())} "
                         f"(named cameras: {', '.join(camera_names())})")
    dist = getattr(getattr(ep, "dist", None), "metadata", {}) or {}
    who = f"camera entry point {name!r} = {ep.value!r} of {dist.get('Name', '?')}"
    try:
        value = ep.load()
        camera = value() if callable(value) and not isinstance(value, PinholeCamera) else value
    except Exception as exc:  # a third-party module failing to import
        raise ValueError(f"{who} failed to load: {type(exc).__name__}: {exc}") from None
    if not isinstance(camera, PinholeCamera):
        raise ValueError(f"{who} is a {type(camera).__name__}, expected a mononav_core.camera model")
    return camera


def camera_from_spec(spec: CameraSpec, key: str = "camera") -> CameraModel:
    """The one parser of a camera given in a config: a name (:func:`camera_names`) or a mapping
    ``{model, width, height, fx, fy, cx, cy, ...}``. ValueError starting with ``key`` (when not
    empty) when bad."""
    where = f"{key}: " if key else ""
    if isinstance(spec, PinholeCamera):
        return spec
    if isinstance(spec, str):
        try:
            return named_camera(spec)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}; or give a camera mapping") from None
    if isinstance(spec, dict):
        try:
            return camera_from_dict(spec)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}not a camera ({exc})") from None
    raise ValueError(f"{where}expected a camera name or mapping, got {type(spec).__name__}")


def camera_from_dict(data: dict) -> CameraModel:
    """Inverse of ``to_dict``: ``{"model": "radtan", "width": ..., ...}``."""
    data = dict(data)
    model = data.pop("model", "pinhole")
    if model not in _MODELS:
        raise ValueError(f"unknown camera model {model!r}; expected one of {sorted(_MODELS)}")
    for key in ("width", "height"):
        value = data.get(key)
        if isinstance(value, bool) or not (isinstance(value, (int, np.integer))
                                           or (isinstance(value, float) and value.is_integer())):
            raise ValueError(f"{key} must be a whole number of pixels, got {value!r}")
        data[key] = int(value)
    for key, value in data.items():
        if key in ("width", "height"):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
            raise ValueError(f"{key} must be a finite number, got {value!r}")
    return _MODELS[model](**data)


_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm")


def _image_size(image_dir: Path) -> tuple[int, int]:
    """(width, height) of the first image in ``image_dir`` (header only)."""
    from PIL import Image

    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise ValueError(f"no Width/Height keys and no image folder {image_dir} to take the size from")
    first = next((p for p in sorted(image_dir.iterdir()) if p.suffix.lower() in _IMAGE_SUFFIXES), None)
    if first is None:
        raise ValueError(f"no Width/Height keys and no images in {image_dir} to take the size from")
    from .datasets.files import MAX_IMAGE_BYTES, file_problem

    problem = file_problem(first, MAX_IMAGE_BYTES)  # a FIFO would block the header read, a device never end
    if problem is not None:
        raise ValueError(f"no Width/Height keys, and the first image {first} (to take the size from) {problem}")
    with Image.open(first) as im:
        return int(im.size[0]), int(im.size[1])


def load_intrinsics_json(path, width: int | None = None, height: int | None = None, model: str | None = None,
                         image_dir=None) -> CameraModel:
    """Read a MonoNav ``intrinsics.json`` (CameraMatrix, DistortionCoefficients, ...).

    The image size comes from the file's ``Width``/``Height`` keys, else ``width``/``height``,
    else the first image of ``image_dir`` (the original's files store no size); with none of
    them the file is refused (no 640x480 is assumed). ``Model`` (or ``model``) is pinhole,
    radtan or fisheye; without one, five coefficients are OpenCV radial-tangential and four
    OpenCV fisheye. Every error is a ValueError starting with the file name.
    """
    from .datasets.files import MAX_JSON_BYTES, read_regular_text
    from .errors import InputError

    path = Path(path)
    try:
        try:
            text = read_regular_text(path, "file", MAX_JSON_BYTES)  # no FIFO, device or huge file
        except InputError as exc:
            raise ValueError(str(exc).removeprefix(f"{path}: file ")) from None
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        K = np.asarray(data["CameraMatrix"], dtype=np.float64)
        dist = [float(v) for v in np.asarray(data.get("DistortionCoefficients", []), dtype=np.float64).ravel()]
        if K.shape != (3, 3):
            raise ValueError(f"CameraMatrix must be 3x3, got shape {K.shape}")
        if not (np.isfinite(K).all() and np.isfinite(dist).all()):
            raise ValueError("CameraMatrix and DistortionCoefficients must be finite numbers")
        model = model or data.get("Model") or ("fisheye" if len(dist) == 4 else "radtan" if dist else "pinhole")
        if model not in _MODELS:
            raise ValueError(f"unknown Model {model!r}; expected one of {sorted(_MODELS)}")
        if ("Width" in data) != ("Height" in data):
            raise ValueError("give both Width and Height, or neither")
        if "Width" in data:
            size = {"width": data["Width"], "height": data["Height"]}
        elif width is not None and height is not None:
            size = {"width": width, "height": height}
        elif image_dir is not None:
            w, h = _image_size(Path(image_dir))
            size = {"width": w, "height": h}
        else:
            raise ValueError("no Width/Height keys and no images to take the size from; add \"Width\" and \"Height\"")
        base = dict(model="pinhole", **size, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
        base = camera_from_dict(base).to_dict()  # validates sizes and numbers
        base.pop("model")
        if model == "fisheye":
            k = (dist + [0.0] * 4)[:4]
            return FisheyeCamera(**base, k1=k[0], k2=k[1], k3=k[2], k4=k[3])
        if model == "radtan":
            k = (dist + [0.0] * 5)[:5]
            return RadTanCamera(**base, k1=k[0], k2=k[1], p1=k[2], p2=k[3], k3=k[4])
        return PinholeCamera(**base)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, ValueError, TypeError) as exc:
        what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{path}: not a MonoNav intrinsics.json ({what})") from None


def save_intrinsics_json(camera: CameraModel, path, rms: float | None = None, extra: dict | None = None) -> None:
    """Write a camera in the MonoNav ``intrinsics.json`` format (plus Width/Height/Model keys)."""
    dist = getattr(camera, "distortion", np.zeros(0))
    data = {
        "RMS": rms,
        "CameraMatrix": camera.K.tolist(),
        "DistortionCoefficients": [float(v) for v in dist],
        "Width": camera.width,
        "Height": camera.height,
        "Model": camera.model,
    }
    data.update(extra or {})
    Path(path).write_text(json.dumps(data, indent=4))
