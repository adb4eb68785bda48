"""The depth-accuracy metrics of the MonoNav paper's Table 1 (the usual monocular-depth set).

Per image, over pixels whose ground truth is valid (finite, inside ``[min_depth_m,
max_depth_m]``) and that have an estimate (finite, > 0):

- ``delta1..3``: share of pixels with ``max(d/g, g/d) < 1.25**i``;
- ``rel``: mean ``|d - g| / g``;
- ``rmse_m``: ``sqrt(mean (d - g)**2)``;
- ``log10``: mean ``|log10 d - log10 g|``;
- ``pcd_m``: point-cloud distance: both images are lifted to 3D points in the camera, and for
  each ground-truth point the distance to the nearest estimated point is averaged (a one-way
  chamfer distance, answered with a KD-tree).

``coverage`` is the share of valid ground-truth pixels that had an estimate: pixels without
one are left out of the per-pixel metrics (so an estimator that says "don't know" is not
punished as if it had guessed), and the coverage says how much was left out.

Over a sequence, :class:`DepthMetricsAccumulator` averages the per-image values (the
convention of the ZoeDepth evaluation: mean over images, not over all pixels pooled).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Optional

import numpy as np
from scipy.spatial import cKDTree

from .camera import PinholeCamera

__all__ = ["PAPER_ZOEDEPTH_MAV", "DepthMetrics", "ground_truth_mask", "depth_to_points",
           "point_cloud_distance", "compute_depth_metrics", "DepthMetricsAccumulator"]

# The MonoNav paper, Table 1: ZoeDepth (ZoeD_N) on the MAV camera images.
PAPER_ZOEDEPTH_MAV = {
    "delta1": 0.62,
    "delta2": 0.85,
    "delta3": 0.95,
    "rel": 0.48,
    "rmse_m": 1.05,
    "log10": 0.11,
    "pcd_m": 0.41,
}


@dataclass(frozen=True)
class DepthMetrics:
    """Metrics of one image (or the mean over images); NaN when nothing was comparable."""

    delta1: float
    delta2: float
    delta3: float
    rel: float
    rmse_m: float
    log10: float
    pcd_m: float
    coverage: float
    pixels: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


def _check_pair(estimate_m: np.ndarray, ground_truth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = np.asarray(estimate_m)
    gt = np.asarray(ground_truth_m)
    if est.ndim != 2 or gt.ndim != 2:
        raise ValueError(f"depth metrics need 2-D depth images, got shapes {est.shape} and {gt.shape}")
    if est.shape != gt.shape:
        raise ValueError(f"estimate of shape {est.shape} does not match ground truth of shape {gt.shape}")
    return est.astype(np.float64), gt.astype(np.float64)


def ground_truth_mask(ground_truth_m: np.ndarray, min_depth_m: float = 1e-3, max_depth_m: float = math.inf) -> np.ndarray:
    g = np.asarray(ground_truth_m)
    with np.errstate(invalid="ignore"):
        return np.isfinite(g) & (g >= min_depth_m) & (g <= max_depth_m)


def depth_to_points(depth_m: np.ndarray, camera: PinholeCamera, mask: np.ndarray, stride: int = 1) -> np.ndarray:
    """(N, 3) camera-frame points of the pixels selected by ``mask`` (every ``stride``-th row/column)."""
    rays = camera.ray_directions()[::stride, ::stride]
    d = np.asarray(depth_m, dtype=np.float64)[::stride, ::stride]
    m = mask[::stride, ::stride]
    r = rays[m]
    return r * (d[m] / r[:, 2])[:, None]


def point_cloud_distance(
    estimate_m: np.ndarray,
    ground_truth_m: np.ndarray,
    camera: PinholeCamera,
    gt_mask: Optional[np.ndarray] = None,
    max_points: int = 40000,
) -> float:
    """Mean distance (m) from each ground-truth point to the nearest estimated point.

    Both clouds are subsampled on the same pixel grid (stride chosen so the ground truth has at
    most about ``max_points`` points), which keeps the cost bounded on large images.
    """
    est, gt = _check_pair(estimate_m, ground_truth_m)
    if camera.shape != gt.shape:
        raise ValueError(f"camera {camera.shape} does not match depth of shape {gt.shape}")
    gmask = ground_truth_mask(gt) if gt_mask is None else gt_mask
    emask = np.isfinite(est) & (est > 0)
    n = int(gmask.sum())
    if n == 0 or not emask.any():
        return math.nan
    stride = max(1, int(math.ceil(math.sqrt(n / max_points))))
    p_gt = depth_to_points(gt, camera, gmask, stride)
    p_est = depth_to_points(est, camera, emask, stride)
    if len(p_gt) == 0 or len(p_est) == 0:
        return math.nan
    dist, _ = cKDTree(p_est).query(p_gt, k=1)
    return float(np.mean(dist))


def compute_depth_metrics(
    estimate_m: np.ndarray,
    ground_truth_m: np.ndarray,
    camera: Optional[PinholeCamera] = None,
    min_depth_m: float = 1e-3,
    max_depth_m: float = math.inf,
    pcd_max_points: int = 40000,
) -> DepthMetrics:
    """The paper's metrics of one estimate against its ground truth (both HxW z-depth, metres).

    ``camera`` is needed for PCD only (NaN without it).
    """
    est, gt = _check_pair(estimate_m, ground_truth_m)
    gmask = ground_truth_mask(gt, min_depth_m, max_depth_m)
    with np.errstate(invalid="ignore"):
        emask = np.isfinite(est) & (est > 0)
    both = gmask & emask
    n_gt = int(gmask.sum())
    n = int(both.sum())
    coverage = n / n_gt if n_gt else math.nan
    if n == 0:
        nan = math.nan
        return DepthMetrics(nan, nan, nan, nan, nan, nan, nan, coverage, 0)
    d, g = est[both], gt[both]
    ratio = np.maximum(d / g, g / d)
    pcd = math.nan
    if camera is not None:
        pcd = point_cloud_distance(est, gt, camera, gt_mask=gmask, max_points=pcd_max_points)
    return DepthMetrics(
        delta1=float(np.mean(ratio < 1.25)),
        delta2=float(np.mean(ratio < 1.25**2)),
        delta3=float(np.mean(ratio < 1.25**3)),
        rel=float(np.mean(np.abs(d - g) / g)),
        rmse_m=float(np.sqrt(np.mean((d - g) ** 2))),
        log10=float(np.mean(np.abs(np.log10(d) - np.log10(g)))),
        pcd_m=pcd,
        coverage=float(coverage),
        pixels=n,
    )


class DepthMetricsAccumulator:
    """Mean of per-image metrics over a sequence (images with no comparable pixel are counted
    in ``images_without_overlap`` and left out of the means)."""

    def __init__(self) -> None:
        self._rows: list[DepthMetrics] = []
        self.images_without_overlap = 0

    def add(self, metrics: DepthMetrics) -> None:
        if metrics.pixels == 0:
            self.images_without_overlap += 1
        else:
            self._rows.append(metrics)

    def __len__(self) -> int:
        return len(self._rows)

    def mean(self) -> DepthMetrics:
        if not self._rows:
            nan = math.nan
            return DepthMetrics(nan, nan, nan, nan, nan, nan, nan, nan, 0)
        values: dict[str, Any] = {}  # pixels: int, the rest float
        for name in DepthMetrics.names():
            column = np.array([getattr(r, name) for r in self._rows], dtype=np.float64)
            if name == "pixels":
                values[name] = int(column.sum())
            else:
                finite = column[np.isfinite(column)]
                values[name] = float(finite.mean()) if len(finite) else math.nan
        return DepthMetrics(**values)
