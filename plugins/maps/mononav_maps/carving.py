"""Free-space carving of fused obstacles that a new depth reading contradicts.

A TSDF update touches only the truncation band around each new reading (Open3D's
``integrate``), so an obstacle fused from a bad far reading survives every later ray that
passes through it and ends metres behind: the end wall of a long hallway, pulled in by a
network's far-field compression, leaves phantom cells across the corridor before the goal
(docs/results.md). Voxblox carves the whole ray; with monocular depth that would also carve
real walls, because near surfaces read too far (ZoeD_N: 0.5 m reads about 1.2 m).

So a reading ``d`` contradicts a cell only when no surface anywhere in the cell could have
produced it: ``d`` exceeds the largest reading the depth error allows for a surface at the
cell's farthest depth, ``envelope(z) = scale_margin * max(z, knee (z / knee)^exponent) +
margin`` (the near-field law over-reads below the knee; beyond it the error envelope is the
scale margin alone, as far-field compression only shortens readings; the additive margin covers
the odometry drift between the frame that fused a cell and this one). The reading compared is
the smallest one over (a superset of) the pixels the cell covers, from a min-pyramid of the
image, so an obstacle in front of the cell keeps it. Each contradiction
is one free vote in the TSDF's own weighted average (value +1, weight 1, as a band update far in
front of a surface would be), so an obstacle seen in W frames needs about as many against it.

The law and the scale margin come from the depth estimator's declared error envelope
(``DepthEstimator.error_envelope``, mononav_core/depth_envelope.py: for the oracle's ZoeD_N
profile knee 2.01 m, exponent 0.353, log error sigma 0.172, scale margin exp(3 sigma) = 1.68), so
switching the estimator changes the carve; the 0.5 m drift margin is the map's own (odometry).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from mononav_core.depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope

# Cells covering more pixels than this are not carved (nearer than about fx * voxel / 32).
_MAX_FOOTPRINT_PX = 32


@dataclass(frozen=True)
class ReadingEnvelope:
    """The largest depth reading a surface at depth z can give (all in metres)."""

    knee_m: float = 2.01
    exponent: float = 0.353
    scale_margin: float = 1.7
    margin_m: float = 0.5

    @classmethod
    def resolve(cls, declared: Optional[DepthErrorEnvelope], sigmas: float, margin_m: float,
                knee_m: Optional[float] = None, exponent: Optional[float] = None,
                scale_margin: Optional[float] = None) -> "ReadingEnvelope":
        """The carving envelope from the depth estimator's declared error (None: the core's
        assumption), each value set by hand where given."""
        env = declared if declared is not None else UNDECLARED_ENVELOPE
        law_knee, law_exponent = (env.near_knee_m, env.near_exponent) if env.has_near_law else (1.0, 1.0)
        return cls(knee_m=float(knee_m if knee_m is not None else law_knee),
                   exponent=float(exponent if exponent is not None else law_exponent),
                   scale_margin=float(scale_margin if scale_margin is not None else env.scale_factor(sigmas)),
                   margin_m=float(margin_m))

    def largest_reading_m(self, z_m: np.ndarray) -> np.ndarray:
        z = np.maximum(np.asarray(z_m, dtype=np.float64), 1e-6)
        near = self.knee_m * (z / self.knee_m) ** self.exponent
        return self.scale_margin * np.where(z < self.knee_m, np.maximum(near, z), z) + self.margin_m

    def contradiction_range_m(self, reading_m: float) -> float:
        """The largest depth at which ``reading_m`` can contradict a surface (the inverse bound)."""
        q = (reading_m - self.margin_m) / self.scale_margin
        if q <= 0:
            return 0.0
        return float(q if q >= self.knee_m else self.knee_m * (q / self.knee_m) ** (1.0 / self.exponent))


def min_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """Level k: the minimum over aligned 2^k x 2^k pixel blocks (edges padded with 0, which
    contradicts nothing)."""
    out = [image]
    for _ in range(levels):
        a = out[-1]
        if a.shape[0] % 2 or a.shape[1] % 2:
            a = np.pad(a, ((0, a.shape[0] % 2), (0, a.shape[1] % 2)), constant_values=0.0)
        # Four strided views: much faster than a reshape and a reduction over two axes.
        out.append(np.minimum(np.minimum(a[0::2, 0::2], a[1::2, 0::2]), np.minimum(a[0::2, 1::2], a[1::2, 1::2])))
    return out


def contradicted_cells(cells: np.ndarray, voxel_m: float, free_depth_m: np.ndarray, K: np.ndarray,
                       T_world_camera: np.ndarray, envelope: ReadingEnvelope) -> np.ndarray:
    """(N,) bool: cells (N, 3) int whose every pixel reads farther than a surface in them could.

    ``free_depth_m`` (H, W): how far each ray is known free (0 where nothing was measured, which
    contradicts nothing); ``K``: the depth image's pinhole intrinsics."""
    out = np.zeros(len(cells), dtype=bool)
    if not len(cells):
        return out
    h, w = free_depth_m.shape
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    p_cam = (cells.astype(np.float64) * voxel_m - t) @ R  # R^T (p - t), row-wise
    half_diag = 0.5 * np.sqrt(3.0) * voxel_m
    z = p_cam[:, 2]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    footprint_px = np.ceil(max(fx, fy) * 2.0 * half_diag / np.maximum(z, 1e-6)) + 1.0
    ahead = z > half_diag
    u = np.full(len(cells), -1, dtype=np.int64)
    v = np.full(len(cells), -1, dtype=np.int64)
    u[ahead] = np.floor(fx * p_cam[ahead, 0] / z[ahead] + cx).astype(np.int64)
    v[ahead] = np.floor(fy * p_cam[ahead, 1] / z[ahead] + cy).astype(np.int64)
    half_px = footprint_px / 2.0
    candidate = (ahead & (footprint_px <= _MAX_FOOTPRINT_PX) & (u - half_px >= 0) & (u + half_px < w)
                 & (v - half_px >= 0) & (v + half_px < h))  # the whole footprint inside the image
    if not candidate.any():
        return out
    idx = np.nonzero(candidate)[0]
    level = np.ceil(np.log2(np.maximum(footprint_px[idx], 1.0))).astype(np.int64)
    pyramid = min_pyramid(free_depth_m, int(level.max()))
    smallest = np.full(len(idx), np.inf)
    for k in np.unique(level):
        sel = level == k
        img, half, size = pyramid[k], half_px[idx[sel]], 2 ** int(k)
        # The footprint [u - f/2, u + f/2] (f <= 2^k) lies within two level-k blocks per axis.
        u0 = np.clip(np.floor((u[idx[sel]] - half) / size).astype(np.int64), 0, img.shape[1] - 1)
        v0 = np.clip(np.floor((v[idx[sel]] - half) / size).astype(np.int64), 0, img.shape[0] - 1)
        u1, v1 = np.minimum(u0 + 1, img.shape[1] - 1), np.minimum(v0 + 1, img.shape[0] - 1)
        smallest[sel] = np.minimum(np.minimum(img[v0, u0], img[v0, u1]), np.minimum(img[v1, u0], img[v1, u1]))
    out[idx] = smallest > envelope.largest_reading_m(z[idx] + half_diag)
    return out


def free_vote(tsdf: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One free observation in a TSDF's weighted average (normalised distance +1, weight 1)."""
    return (tsdf * weight + 1.0) / (weight + 1.0), weight + 1.0
