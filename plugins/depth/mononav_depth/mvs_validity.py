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


def winner(cost: np.ndarray, inverse_depths: np.ndarray, with_second: bool = True, support: int = 3) -> Winner:
    """Winner-take-all over axis 0 of an (N, H, W) cost volume (inf = no measurement).

    One pass over the hypotheses keeps the two lowest local minima per pixel (a local minimum
    is not above either neighbour and strictly below one; the ends count when the curve
    rises from them). ``support``: hypotheses that must be measured on each side of the
    winner, so a curve cut off by the source's image border (the true match outside it) does
    not "win" at the edge of what is seen. ``with_second=False`` skips the second minimum
    (``second_cost`` is then inf) and takes the plain least cost.
    """
    n, h, w = cost.shape
    inf = np.float32(np.inf)
    best = np.full((h, w), inf, dtype=np.float32)
    second = np.full((h, w), inf, dtype=np.float32)
    index = np.zeros((h, w), dtype=np.uint16)
    larger = np.empty((h, w), dtype=np.float32)
    for k in range(n):
        ck = cost[k]
        if with_second:
            # Local minimum: below the previous hypothesis, not above the next (the leftmost
            # point of a plateau counts). Out-of-range neighbours count as inf.
            is_min = np.ones((h, w), dtype=bool) if k == 0 else np.less(ck, cost[k - 1])
            if k + 1 < n:
                is_min &= np.less_equal(ck, cost[k + 1])
            candidate = np.where(is_min, ck, inf)
            # Branch-free running top two: second = min(second, max(best, x)), best = min(best, x).
            np.maximum(best, candidate, out=larger)
            np.minimum(second, larger, out=second)
        else:
            candidate = ck
        index[np.less(candidate, best)] = k
        np.minimum(best, candidate, out=best)
    index = index.astype(np.intp)

    flat = cost.reshape(n, -1)
    k = index.ravel()
    pixels = np.arange(k.size)
    interior = (k >= support) & (k < n - support) & np.isfinite(best.ravel())
    for j in range(1, support + 1):
        interior &= np.isfinite(flat[np.clip(k - j, 0, n - 1), pixels]) & np.isfinite(flat[np.clip(k + j, 0, n - 1), pixels])
    c_minus = flat[np.clip(k - 1, 0, n - 1), pixels]
    c_plus = flat[np.clip(k + 1, 0, n - 1), pixels]
    c0 = best.ravel()

    # Parabola through (k-1, k, k+1): vertex offset in hypothesis steps, within half a step.
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        curvature = c_minus - 2.0 * c0 + c_plus
        offset = np.where(interior & (curvature > 1e-9), 0.5 * (c_minus - c_plus) / curvature, 0.0)
    offset = np.clip(np.nan_to_num(offset), -0.5, 0.5)
    step = (inverse_depths[-1] - inverse_depths[0]) / (n - 1)
    inv = (inverse_depths[k] + offset * step).reshape(h, w).astype(np.float32)
    return Winner(index, inv, best, second, interior.reshape(h, w))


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
