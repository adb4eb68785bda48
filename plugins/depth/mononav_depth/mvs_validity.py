"""From cost volumes to depth, and the per-pixel tests that decide whether a depth is trusted.

- ``winner``: the hypothesis of least cost, refined by a parabola through its neighbours (in
  inverse depth, where the hypotheses are uniform), with the cost of the best *other* local
  minimum for the uniqueness (ambiguity) test.
- ``parallax_gain``: how many pixels the match moves in a source when the depth changes by a
  factor (1 + 1): z * |d u_src / d z|. One pixel of matching error is a relative depth error of
  about 1 / gain, so near the focus of expansion (flying straight) and under a pure rotation,
  where the gain goes to zero, depth is unobservable and must not be reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mononav_core.camera import PinholeCamera


@dataclass(frozen=True)
class Winner:
    """Per-pixel result of a cost volume (all HxW).

    ``index``: best hypothesis; ``inverse_depth``: refined inverse depth (1/m);
    ``cost``: least cost; ``second_cost``: least cost among the other local minima (inf if
    none); ``interior``: the best hypothesis is not at either end of the range.
    """

    index: np.ndarray
    inverse_depth: np.ndarray
    cost: np.ndarray
    second_cost: np.ndarray
    interior: np.ndarray


class StreamingWinner:
    """Winner-take-all over cost planes pushed one at a time, in hypothesis order.

    Keeps the two lowest local minima per pixel (a local minimum is below the previous
    hypothesis and not above the next, so the leftmost point of a plateau counts; the ends
    count when the curve rises from them). A plane's local-minimum test needs the next plane,
    so each plane is judged when the next one arrives (and the last one in ``finish``).
    ``with_second=False`` keeps only the plain least cost (``second_cost`` is then inf).
    Pushed planes must stay unchanged until the next push.
    """

    def __init__(self, shape: tuple[int, int], with_second: bool = True):
        inf = np.float32(np.inf)
        self.with_second = with_second
        self.best = np.full(shape, inf, dtype=np.float32)
        self.second = np.full(shape, inf, dtype=np.float32)
        self.index = np.zeros(shape, dtype=np.uint16)
        self._larger = np.empty(shape, dtype=np.float32)
        self._inf_plane = np.full(shape, inf, dtype=np.float32)
        self._prev = self._inf_plane
        self._current: np.ndarray | None = None
        self._k = -1

    def push(self, plane: np.ndarray) -> None:
        if not self.with_second:
            self._k += 1
            self.index[np.less(plane, self.best)] = self._k
            np.minimum(self.best, plane, out=self.best)
            return
        if self._current is not None:
            self._judge(plane)
        self._current = plane
        self._k += 1

    def _judge(self, nxt: np.ndarray) -> None:
        c = self._current
        candidate = np.where(np.less(c, self._prev) & np.less_equal(c, nxt), c, np.float32(np.inf))
        # Branch-free running top two: second = min(second, max(best, x)), best = min(best, x).
        np.maximum(self.best, candidate, out=self._larger)
        np.minimum(self.second, self._larger, out=self.second)
        self.index[np.less(candidate, self.best)] = self._k
        np.minimum(self.best, candidate, out=self.best)
        self._prev = c

    def finish(self, gather, inverse_depths: np.ndarray, support: int = 3) -> "Winner":
        """The result; ``gather(k)`` returns the cost at hypotheses ``k`` (flat, one per pixel).

        ``support``: hypotheses that must be measured on each side of the winner, so a curve cut
        off by the source's image border (the true match outside it) does not "win" at the edge
        of what is seen. The winner is refined by a parabola through its neighbours.
        """
        if self.with_second and self._current is not None:
            self._judge(self._inf_plane)
            self._current = None
        n = len(inverse_depths)
        h, w = self.best.shape
        k = self.index.ravel().astype(np.intp)
        c0 = self.best.ravel()
        interior = (k >= support) & (k < n - support) & np.isfinite(c0)
        for j in range(1, support + 1):
            interior &= np.isfinite(gather(np.clip(k - j, 0, n - 1))) & np.isfinite(gather(np.clip(k + j, 0, n - 1)))
        c_minus, c_plus = gather(np.clip(k - 1, 0, n - 1)), gather(np.clip(k + 1, 0, n - 1))
        # Parabola through (k-1, k, k+1): vertex offset in hypothesis steps, within half a step.
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            curvature = c_minus - 2.0 * c0 + c_plus
            offset = np.where(interior & (curvature > 1e-9), 0.5 * (c_minus - c_plus) / curvature, 0.0)
        offset = np.clip(np.nan_to_num(offset), -0.5, 0.5)
        step = (inverse_depths[-1] - inverse_depths[0]) / (n - 1)
        inv = (inverse_depths[k] + offset * step).reshape(h, w).astype(np.float32)
        return Winner(k.reshape(h, w), inv, self.best, self.second, interior.reshape(h, w))


def volume_gather(cost: np.ndarray):
    """``gather(k)`` for :meth:`StreamingWinner.finish` reading an (N, H, W) volume."""
    n, h, w = cost.shape
    flat = cost.ravel()
    pixels = np.arange(h * w)

    def gather(k: np.ndarray) -> np.ndarray:
        return flat[k * (h * w) + pixels]

    return gather


def winner(cost: np.ndarray, inverse_depths: np.ndarray, with_second: bool = True, support: int = 3) -> Winner:
    """Winner-take-all over axis 0 of an (N, H, W) cost volume (inf = no measurement)."""
    tracker = StreamingWinner(cost.shape[1:], with_second)
    for plane in cost:
        tracker.push(plane)
    return tracker.finish(volume_gather(cost), inverse_depths, support)


def visible_hypothesis_range(
    a: np.ndarray, b: np.ndarray, inverse_depths: np.ndarray, source: PinholeCamera, margin_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """First and last hypothesis index (HxW int) at which the source sees each reference pixel.

    The source pixel at inverse depth w is the projection of a + b w (scaled z a + b), so
    "in front of the camera and at least ``margin_px`` inside the image" is a set of linear
    inequalities alpha + beta w >= 0 in w: their intersection is one interval, computed in
    closed form instead of testing every hypothesis. Empty ranges have first > last.
    """
    n = len(inverse_depths)
    w0 = inverse_depths[0]
    step = (inverse_depths[-1] - inverse_depths[0]) / (n - 1)
    lo_u, hi_u = margin_px - 0.5, source.width - 0.5 - margin_px
    lo_v, hi_v = margin_px - 0.5, source.height - 0.5 - margin_px
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b
    constraints = [
        (az - 1e-6, np.full(az.shape, bz)),  # in front of the source camera
        (ax - lo_u * az, np.full(az.shape, bx - lo_u * bz)),
        (hi_u * az - ax, np.full(az.shape, hi_u * bz - bx)),
        (ay - lo_v * az, np.full(az.shape, by - lo_v * bz)),
        (hi_v * az - ay, np.full(az.shape, hi_v * bz - by)),
    ]
    first = np.zeros(az.shape, dtype=np.int64)
    last = np.full(az.shape, n - 1, dtype=np.int64)
    for alpha, beta in constraints:
        # alpha + beta (w0 + k step) >= 0  <=>  A + B k >= 0
        A = alpha + beta * w0
        B = beta * step
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = -A / B
        pos, neg, zero = B > 1e-12, B < -1e-12, np.abs(B) <= 1e-12
        first = np.where(pos, np.maximum(first, np.ceil(np.where(pos, bound, 0)).astype(np.int64)), first)
        last = np.where(neg, np.minimum(last, np.floor(np.where(neg, bound, 0)).astype(np.int64)), last)
        # A constant constraint either always or never holds.
        never = zero & (A < 0)
        first = np.where(never, n, first)
    return np.clip(first, 0, n), np.clip(last, -1, n - 1)


def source_projection_terms(
    reference: PinholeCamera, source: PinholeCamera, T_source_reference: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel a = K_src R r (HxWx3) and b = K_src t (3,) so that the source pixel of the
    reference pixel at depth z is the projection of z a + b (r = K_ref^-1 [u, v, 1])."""
    h, w = reference.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    r = np.stack([(u - reference.cx) / reference.fx, (v - reference.cy) / reference.fy, np.ones((h, w))], axis=-1)
    M = source.K @ T_source_reference[:3, :3]
    a = r @ M.T
    b = source.K @ T_source_reference[:3, 3]
    return a, b


def parallax_gain_and_visibility(
    a: np.ndarray, b: np.ndarray, depth_m: np.ndarray, source: PinholeCamera, margin_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """z |du/dz| (pixels per unit relative depth change) and whether the point is seen by the source.

    With p(z) = z a + b: du/dz = (a_x b_z - a_z b_x) / p_z^2 and likewise for v.
    """
    z = depth_m.astype(np.float64)
    p = z[..., None] * a + b
    pz = p[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        du = (a[..., 0] * b[2] - a[..., 2] * b[0]) / (pz * pz)
        dv = (a[..., 1] * b[2] - a[..., 2] * b[1]) / (pz * pz)
        gain = z * np.hypot(du, dv)
        us, vs = p[..., 0] / pz, p[..., 1] / pz
    seen = (
        (pz > 1e-6)
        & (us >= margin_px - 0.5)
        & (us <= source.width - 0.5 - margin_px)
        & (vs >= margin_px - 0.5)
        & (vs <= source.height - 0.5 - margin_px)
    )
    gain = np.where(seen & np.isfinite(gain), gain, 0.0)
    return gain, seen


def source_pixel_distance(a: np.ndarray, b: np.ndarray, depth_a_m: np.ndarray, depth_b_m: np.ndarray) -> np.ndarray:
    """Distance (pixels) in the source between the projections of two depths along each reference ray."""
    pa = depth_a_m[..., None] * a + b
    pb = depth_b_m[..., None] * a + b
    du = pa[..., 0] / pa[..., 2] - pb[..., 0] / pb[..., 2]
    dv = pa[..., 1] / pa[..., 2] - pb[..., 1] / pb[..., 2]
    return np.where(np.isfinite(du) & np.isfinite(dv), np.hypot(du, dv), np.inf)


# Inverse depth is quantised to this many steps per 1/m for OpenCV's region grower (int16).
_SPECKLE_STEPS_PER_INV_M = 1000.0


def remove_small_regions(depth_m: np.ndarray, max_region_px: int, max_step_inv_m: float) -> np.ndarray:
    """``depth_m`` with every connected region of fewer than ``max_region_px`` pixels set to NaN.

    Neighbouring pixels belong to one region when their inverse depths differ by at most
    ``max_step_inv_m``. A wrong match that passes every per-pixel test tends to be a small island
    (a repeated texture, a specular patch) while a real surface is a large connected one: this is
    the speckle filter of semi-global matching pipelines (Hirschmueller 2008, sec. 4.4; OpenCV's
    ``filterSpeckles``, used here, over an int16 quantised inverse depth)."""
    if max_region_px <= 0:
        return depth_m
    valid = np.isfinite(depth_m) & (depth_m > 0)
    if not valid.any():
        return depth_m
    scaled = np.zeros(depth_m.shape, dtype=np.int16)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(valid, 1.0 / np.where(valid, depth_m, 1.0), 0.0)
    # Quantised to at least 1 so that no valid pixel takes the 'invalid' value 0.
    scaled[valid] = np.clip(np.round(inverse[valid] * _SPECKLE_STEPS_PER_INV_M), 1, np.iinfo(np.int16).max)
    max_diff = max(1, int(round(max_step_inv_m * _SPECKLE_STEPS_PER_INV_M)))
    cv2.filterSpeckles(scaled, 0, int(max_region_px), max_diff)
    return np.where(scaled > 0, depth_m, np.nan).astype(depth_m.dtype, copy=False)
