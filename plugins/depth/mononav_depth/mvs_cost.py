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


class ZnccSweep:
    """Cost planes 1 - ZNCC in [0, 2] of one source against the reference, one hypothesis at a time.

    ``visible_first``/``visible_last`` (HxW int) bound the hypotheses at which each reference
    pixel's window lies inside the source image (see ``mvs_validity.visible_hypothesis_range``);
    outside them the cost is inf (no measurement), so a match can never be made against the
    replicated border. The per-plane arithmetic uses cv2 calls into preallocated buffers: on
    these small images numpy's per-call overhead and temporaries cost more than the maths.
    """

    def __init__(
        self,
        ref: ReferenceStatistics,
        source_gray: np.ndarray,
        homographies: np.ndarray,
        visible_first: np.ndarray,
        visible_last: np.ndarray,
    ):
        self.ref = ref
        self.source_gray = source_gray
        self.homographies = homographies
        self.visible_first = visible_first
        self.visible_last = visible_last
        h, w = ref.gray.shape
        self._inv_std_ref = (1.0 / np.maximum(ref.std, np.float32(1e-6))).astype(np.float32)
        self._buffers = [np.empty((h, w), np.float32) for _ in range(7)]

    def __len__(self) -> int:
        return len(self.homographies)

    def plane(self, k: int, out: np.ndarray) -> np.ndarray:
        """Write the cost of hypothesis ``k`` into ``out`` (HxW float32) and return it."""
        ref = self.ref
        h, w = ref.gray.shape
        warped, squared, product, mean_s, mean_ss, mean_rs, scratch = self._buffers
        win, border = ref.window, cv2.BORDER_REFLECT
        cv2.warpPerspective(
            self.source_gray, self.homographies[k], (w, h), dst=warped,
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE,
        )
        cv2.multiply(warped, warped, dst=squared)
        cv2.multiply(warped, ref.gray, dst=product)
        cv2.boxFilter(warped, -1, win, dst=mean_s, borderType=border)
        cv2.boxFilter(squared, -1, win, dst=mean_ss, borderType=border)
        cv2.boxFilter(product, -1, win, dst=mean_rs, borderType=border)
        # std_s = sqrt(max(E[s^2] - E[s]^2, floor)); cov = E[rs] - E[r] E[s]; ncc = cov / (std_r std_s)
        cv2.multiply(mean_s, mean_s, dst=scratch)
        cv2.subtract(mean_ss, scratch, dst=mean_ss)
        cv2.max(mean_ss, _VARIANCE_FLOOR, dst=mean_ss)
        cv2.sqrt(mean_ss, dst=mean_ss)
        cv2.multiply(ref.mean, mean_s, dst=scratch)
        cv2.subtract(mean_rs, scratch, dst=mean_rs)
        cv2.multiply(mean_rs, self._inv_std_ref, dst=mean_rs)
        cv2.divide(mean_rs, mean_ss, dst=mean_rs)
        cv2.subtract(1.0, mean_rs, dst=out)
        np.clip(out, 0.0, 2.0, out=out)
        out[(self.visible_first > k) | (self.visible_last < k)] = np.inf
        return out

    def volume(self) -> np.ndarray:
        """All planes: (N, H, W) float32."""
        h, w = self.ref.gray.shape
        cost = np.empty((len(self), h, w), dtype=np.float32)
        for k in range(len(self)):
            self.plane(k, cost[k])
        return cost


def mean_of_measured(costs: list[np.ndarray]) -> np.ndarray:
    """Elementwise mean over the arrays that measured a value (inf = not measured; inf where none did)."""
    if len(costs) == 1:
        return costs[0]
    if len(costs) == 2:
        # inf + x = inf: where both measured the mean, elsewhere the one that did (or inf).
        a, b = costs
        both = a + b
        return np.where(np.isfinite(both), both * np.float32(0.5), np.minimum(a, b))
    total = np.zeros_like(costs[0])
    count = np.zeros(costs[0].shape, dtype=np.float32)
    for v in costs:
        measured = np.isfinite(v)
        count += measured
        total += np.where(measured, v, np.float32(0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        total /= count
    total[count == 0] = np.inf
    return total
