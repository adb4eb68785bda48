"""Plane-sweep photometric cost volume: zero-mean NCC between the reference and warped sources.

For each depth hypothesis ``d`` the scene is taken to be the fronto-parallel plane Z = d of
the reference camera. With X_src = R X_ref + t (``T_source_reference``) and the plane
n^T X_ref = d (n = [0, 0, 1]), every point on it satisfies X_src = (R + t n^T / d) X_ref, so
the plane-induced homography taking reference pixels to source pixels is

    H(d) = K_src (R + t n^T / d) K_ref^-1

(Hartley & Zisserman, "Multiple View Geometry", 2nd ed., result 13.1; the sign of the t n^T
term follows from writing the plane as n^T X = d rather than n^T X + d = 0). Each source is
warped into the reference image with ``cv2.warpPerspective`` and compared over a square
window with zero-mean normalised cross-correlation, which ignores an affine brightness change
(gain and offset) between the views. Window sums use box filters.
"""

from __future__ import annotations

import cv2
import numpy as np

from mononav_core.camera import PinholeCamera

# Variances below this (in [0, 1] intensity units squared) are treated as no signal.
_VARIANCE_FLOOR = 1e-8


def inverse_depth_hypotheses(min_depth_m: float, max_depth_m: float, count: int) -> np.ndarray:
    """``count`` depths (m) uniform in inverse depth, nearest first."""
    return (1.0 / np.linspace(1.0 / min_depth_m, 1.0 / max_depth_m, count)).astype(np.float64)


def plane_sweep_homographies(
    reference: PinholeCamera, source: PinholeCamera, T_source_reference: np.ndarray, depths_m: np.ndarray
) -> np.ndarray:
    """(N, 3, 3) homographies taking reference pixels to source pixels, one per depth plane."""
    R = T_source_reference[:3, :3]
    t = T_source_reference[:3, 3]
    n = np.array([0.0, 0.0, 1.0])
    K_ref_inv = np.linalg.inv(reference.K)
    planes = R[None] + np.einsum("i,j->ij", t, n)[None] / np.asarray(depths_m)[:, None, None]
    return source.K[None] @ planes @ K_ref_inv[None]


def to_gray(image_rgb: np.ndarray) -> np.ndarray:
    """HxWx3 uint8 RGB -> HxW float32 luminance in [0, 1]."""
    return cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) * np.float32(1.0 / 255.0)


class ReferenceStatistics:
    """Window mean and standard deviation of the reference image, computed once per frame."""

    def __init__(self, gray: np.ndarray, window_px: int):
        self.gray = gray
        self.window = (int(window_px), int(window_px))
        self.mean = self.box(gray)
        var = self.box(gray * gray) - self.mean * self.mean
        self.std = np.sqrt(np.maximum(var, 0.0)).astype(np.float32)

    def box(self, image: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(image, -1, self.window, normalize=True, borderType=cv2.BORDER_REFLECT)


def zncc_cost_volume(
    ref: ReferenceStatistics,
    source_gray: np.ndarray,
    homographies: np.ndarray,
    visible_first: np.ndarray,
    visible_last: np.ndarray,
    sum_into: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(N, H, W) float32 cost 1 - ZNCC in [0, 2] per depth plane; inf where the source does not see.

    ``visible_first``/``visible_last`` (HxW int) bound the hypotheses at which each reference
    pixel's window lies inside the source image (see ``mvs_validity.visible_hypothesis_range``);
    outside them the cost is inf (no measurement), so a match can never be made against the
    replicated border. ``sum_into=(total, count)``: (N, H, W) float32 arrays to which the
    measured costs and their count are added while each plane is still in cache.
    """
    h, w = ref.gray.shape
    n = len(homographies)
    cost = np.empty((n, h, w), dtype=np.float32)
    inv_std_ref = 1.0 / np.maximum(ref.std, np.float32(1e-6))
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    for k in range(n):
        warped = cv2.warpPerspective(source_gray, homographies[k], (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
        # One 3-channel box filter instead of three single-channel ones.
        mean_s, mean_ss, mean_rs = cv2.split(ref.box(cv2.merge([warped, warped * warped, warped * ref.gray])))
        var_s = np.maximum(mean_ss - mean_s * mean_s, _VARIANCE_FLOOR)
        ncc = (mean_rs - ref.mean * mean_s) * inv_std_ref / np.sqrt(var_s)
        c = cost[k]
        np.subtract(1.0, np.clip(ncc, -1.0, 1.0), out=c)
        unseen = (visible_first > k) | (visible_last < k)
        if sum_into is not None:
            seen = ~unseen
            sum_into[0][k] += np.where(seen, c, np.float32(0.0))
            sum_into[1][k] += seen
        c[unseen] = np.inf
    return cost
