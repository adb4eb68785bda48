"""The collision monitor's depth views: one depth image reduced to blocks, each block's
admissible surface segment along its ray (from the estimator's error envelope, on the near
side), what the camera saw, and the envelope the monitor applies (:mod:`mononav_core.collision_monitor`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from numpy.typing import ArrayLike

from .camera_models import PinholeCamera
from .depth_envelope import DepthErrorEnvelope
from .monitor_settings import CollisionMonitorSettings

__all__ = ["FrameObstacles", "reduce_view", "nearest_surface_m", "DepthLaw", "resolve_law", "in_view"]


@dataclass
class FrameObstacles:
    """One view of one depth frame, reduced for the check (all in that view's camera frame).

    ``T_level_view``: 4x4, the view camera in the level body frame at capture (roll and pitch
    from the frame's attitude, heading 0, origin the body). ``near`` / ``far`` (N, 3): the ends
    of each block's admissible surface segment (depths z_lo, z_hi along its ray) in that level
    frame, ``inflation`` the distance bound's allowance; ``seen`` the (bh, bw) blocks with a
    valid reading in range (what the camera checked)."""

    time_s: float
    height_m: float
    T_level_view: np.ndarray
    camera: PinholeCamera
    block_px: int
    near: np.ndarray
    far: np.ndarray
    inflation: np.ndarray
    seen: np.ndarray
    frame_index: int = 0
    pose_xyyaw: Optional[tuple[float, float, float]] = None  # the estimated body pose at capture (world x, y, yaw), for odometry_check

    def __post_init__(self) -> None:
        # Bounds of each segment (widened by its inflation), for the cheap pre-selection of a check.
        i = self.inflation[:, None]
        self.box_lo = np.minimum(self.near, self.far) - i
        self.box_hi = np.maximum(self.near, self.far) + i
        self.T_view_level = np.linalg.inv(self.T_level_view)

    def candidates(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of the segments whose bounds meet the box ``lo`` .. ``hi`` (3,)."""
        b0, b1 = self.box_lo, self.box_hi
        keep = ((b1[:, 0] >= lo[0]) & (b0[:, 0] <= hi[0]) & (b1[:, 1] >= lo[1]) & (b0[:, 1] <= hi[1])
                & (b1[:, 2] >= lo[2]) & (b0[:, 2] <= hi[2]))
        return np.flatnonzero(keep)


def _block_reduce(values: np.ndarray, block: int, how: np.ufunc, pad: float) -> np.ndarray:
    """``how`` (np.minimum, np.maximum, np.add) over block x block tiles; the last row and
    column of tiles are padded with ``pad`` (a value that does not change the answer)."""
    h, w = values.shape
    if block == 1:
        return values
    H, W = -(-h // block) * block, -(-w // block) * block
    padded = np.full((H, W), pad, dtype=values.dtype)
    padded[:h, :w] = values
    # One strided view per offset in the tile, combined elementwise (much faster than a
    # reduction over two axes of a reshaped array).
    out = padded[0::block, 0::block].copy()
    for i in range(block):
        for j in range(block):
            if i or j:
                how(out, padded[i::block, j::block], out=out)
    return out


def nearest_surface_m(reading_m: ArrayLike, k: float, knee_m: float = 0.0, exponent: float = 1.0,
                      max_factor: float = 1.0) -> np.ndarray:
    """The nearest true depth a reading allows: the estimator reads a surface at g as
    s * law(g) with law(g) = knee (g / knee)^exponent below the knee (at most max_factor * g) and g
    beyond it, and a scale error s <= k; so g >= max(law^-1(d / k), d / (k max_factor))."""
    q = np.asarray(reading_m, dtype=np.float64) / k
    if knee_m <= 0 or exponent >= 1.0:
        return q
    with np.errstate(invalid="ignore"):
        inverse = np.where(q < knee_m, knee_m * (np.minimum(q, knee_m) / knee_m) ** (1.0 / exponent), q)
    return np.maximum(inverse, q / max_factor)


def reduce_view(depth_m: np.ndarray, camera: PinholeCamera, k: float, max_range_m: float, block_angle_rad: float,
                knee_m: float = 0.0, exponent: float = 1.0, max_factor: float = 1.0, law_margin: float = 1.0,
                ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(block_px, rays, z_lo, z_hi, inflation, seen) of one depth image (see FrameObstacles)."""
    d = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0)
    block = max(1, int(block_angle_rad * min(camera.fx, camera.fy)))
    dmin = _block_reduce(np.where(ok, d, np.inf), block, np.minimum, np.inf)
    dmax = _block_reduce(np.where(ok, d, -np.inf), block, np.maximum, -np.inf)
    # A block is seen when every pixel of it has a reading (a pixel without one could hide anything).
    missing = _block_reduce((~ok).astype(np.int32), block, np.add, 0)
    dmin[~np.isfinite(dmin)] = np.nan  # no reading in the block
    h, w = d.shape
    bh, bw = dmin.shape
    # Block centre on the pixel grid (a partial last block: the centre of its real pixels).
    u0 = np.arange(bw) * block
    v0 = np.arange(bh) * block
    uc = u0 + (np.minimum(block, w - u0) - 1) / 2.0
    vc = v0 + (np.minimum(block, h - v0) - 1) / 2.0
    seen = np.isfinite(dmin) & (missing == 0)
    # Obstacles: every reading whose admissible surface can begin within max_range_m (a reading
    # beyond it may stand for a surface nearer than it: it counts while d / k is in range).
    lo_all = np.minimum(dmin / k, nearest_surface_m(dmin, law_margin, knee_m, exponent, max_factor))
    vv, uu = np.nonzero(np.isfinite(dmin) & (lo_all <= max_range_m))
    rays = np.stack([(uc[uu] - camera.cx) / camera.fx, (vc[vv] - camera.cy) / camera.fy, np.ones(len(uu))], axis=-1)
    # Every pixel centre of a block lies within (block - 1) / 2 px of its centre in u and v:
    # its ray at depth z is within z * beta of the block ray at z.
    half = (block - 1) / 2.0
    beta = math.hypot(half / camera.fx, half / camera.fy)
    z_lo = lo_all[vv, uu]
    z_hi = dmax[vv, uu] * k
    return block, rays, z_lo, z_hi, z_hi * beta, seen


@dataclass(frozen=True)
class DepthLaw:
    """The envelope the monitor applies: scale factor k and near-field law (knee 0: none)."""

    k: float
    knee_m: float
    exponent: float
    max_factor: float
    from_estimator: bool

    def describe(self) -> dict[str, Any]:
        return {"k": round(self.k, 4), "near_knee_m": self.knee_m, "near_exponent": self.exponent,
                "near_max_factor": self.max_factor, "from": "estimator" if self.from_estimator else "settings"}


def resolve_law(settings: CollisionMonitorSettings, envelope: DepthErrorEnvelope) -> DepthLaw:
    """Hand-set values win; the rest come from the estimator's declared envelope."""
    s = settings
    by_hand = (s.depth_near_factor, s.depth_near_knee_m, s.depth_near_exponent, s.depth_near_max_factor)
    knee = envelope.near_knee_m if envelope.has_near_law else 0.0
    return DepthLaw(
        k=float(s.depth_near_factor if s.depth_near_factor is not None else envelope.scale_factor(s.depth_sigmas)),
        knee_m=float(s.depth_near_knee_m if s.depth_near_knee_m is not None else knee),
        exponent=float(s.depth_near_exponent if s.depth_near_exponent is not None else envelope.near_exponent),
        max_factor=float(s.depth_near_max_factor if s.depth_near_max_factor is not None else envelope.near_max_factor),
        from_estimator=all(v is None for v in by_hand))



def in_view(p: np.ndarray, fo: FrameObstacles, max_range_m: float) -> np.ndarray:
    """(M,) True where a path sample (view camera frame) projects onto a block with a valid
    reading in range, in front of the camera and within max_range_m."""
    cam = fo.camera
    z = p[:, 2]
    out = np.zeros(len(p), dtype=bool)
    front = (z > 1e-6) & (z <= max_range_m)
    if not np.any(front):
        return out
    u = cam.fx * p[front, 0] / z[front] + cam.cx
    v = cam.fy * p[front, 1] / z[front] + cam.cy
    inside = (u >= -0.5) & (u < cam.width - 0.5) & (v >= -0.5) & (v < cam.height - 0.5)
    bu = np.clip(np.floor((u + 0.5) / fo.block_px).astype(int), 0, fo.seen.shape[1] - 1)
    bv = np.clip(np.floor((v + 0.5) / fo.block_px).astype(int), 0, fo.seen.shape[0] - 1)
    out[np.nonzero(front)[0]] = inside & fo.seen[bv, bu]
    return out
