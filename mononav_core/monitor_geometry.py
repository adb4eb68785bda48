"""The collision monitor's swept-volume geometry: the arc a setpoint flies, SE(2) poses, the
distance from path samples to the depth readings' admissible surface segments, and the clear
length along a path (:mod:`mononav_core.collision_monitor`)."""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

__all__ = ["arc_poses", "segment_distances", "free_length", "closing_free_length", "shorter_free", "wrap_angle", "compose_se2"]

# The stretch of path over which closing is measured (closing_free_length): five 2 cm samples.
CLOSING_WINDOW_M = 0.1


def arc_poses(vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float, t_s: np.ndarray) -> np.ndarray:
    """(N, 3) x, y, yaw after ``t_s`` under constant body velocity and yaw rate from the origin
    heading +x (closed form of the arc ``fly_setpoints`` integrates)."""
    t = np.asarray(t_s, dtype=np.float64)
    r = float(yaw_rate_rad_s)
    if abs(r) < 1e-9:
        return np.stack([vx_m_s * t, vy_m_s * t, np.zeros_like(t)], axis=-1)
    s, c = np.sin(r * t), np.cos(r * t)
    x = (vx_m_s * s + vy_m_s * (c - 1.0)) / r
    y = (vx_m_s * (1.0 - c) + vy_m_s * s) / r
    return np.stack([x, y, r * t], axis=-1)


def wrap_angle(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def compose_se2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) pose ``a`` then ``b`` (b expressed in a's frame); poses are (x, y, yaw)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def segment_distances(points: np.ndarray, near: np.ndarray, far: np.ndarray, inflation: np.ndarray,
                      half_height_m: float) -> np.ndarray:
    """(M,) lower bounds of the horizontal distance from each of ``points`` (M, 3; level frame,
    z up) to the parts of the segments ``near[k]`` -> ``far[k]`` (N, 3; where reading k allows a
    surface) that lie within ``half_height_m`` of the points' heights (the band of heights
    spanned by the points, widened by ``half_height_m`` and each segment's ``inflation``, the
    bound on how far the block's pixels lie from its ray); the inflation is then subtracted.
    ``inf`` where no segment reaches the band."""
    out = np.full(len(points), np.inf)
    if len(near) == 0 or len(points) == 0:
        return out
    lo = float(points[:, 2].min()) - half_height_m - inflation
    hi = float(points[:, 2].max()) + half_height_m + inflation
    dz = far[:, 2] - near[:, 2]
    flat = np.abs(dz) < 1e-12
    safe = np.where(flat, 1.0, dz)
    ta, tb = (lo - near[:, 2]) / safe, (hi - near[:, 2]) / safe
    t_min, t_max = np.minimum(ta, tb), np.maximum(ta, tb)
    # A level segment is in the band or not at all; a sloped one over the part whose heights are in it.
    keep = np.where(flat, (near[:, 2] >= lo) & (near[:, 2] <= hi), (t_max >= 0.0) & (t_min <= 1.0))
    t0 = np.where(flat, 0.0, np.clip(t_min, 0.0, 1.0))
    t1 = np.where(flat, 1.0, np.clip(t_max, 0.0, 1.0))
    if not np.any(keep):
        return out
    a = near[keep, :2] + t0[keep, None] * (far[keep, :2] - near[keep, :2])
    b = near[keep, :2] + t1[keep, None] * (far[keep, :2] - near[keep, :2])
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    p = points[:, None, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(L2 > 0, np.einsum("mnk,nk->mn", p - a[None], ab) / L2, 0.0)
    u = np.clip(np.nan_to_num(u), 0.0, 1.0)
    diff = p - (a[None] + u[..., None] * ab[None])
    d = np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)) - inflation[keep]
    return d.min(axis=1)



def free_length(distances: np.ndarray, lengths: np.ndarray, radius_m: float) -> Optional[float]:
    """Path length clear of ``radius_m`` before the first conflicting sample (None: all clear).
    The start is where the body already is: a path that starts nearer than ``radius_m`` may go
    on as long as it comes no nearer than it starts (the rule the loop holds recoveries to)."""
    if not len(distances):
        return None
    if np.isnan(distances[0]):
        return 0.0
    need = min(radius_m, float(distances[0]))
    bad = np.nonzero(~(distances[1:] >= need))[0]  # NaN (a source that cannot say) is a conflict
    if not len(bad):
        return None
    return float(lengths[bad[0]])  # sample bad[0] + 1 conflicts: clear up to the one before it


def closing_free_length(distances: np.ndarray, lengths: np.ndarray, radius_m: float, rate: float,
                        window_m: float = CLOSING_WINDOW_M) -> Optional[float]:
    """:func:`free_length` for the part of the sweep that closes on what it meets: a sample
    nearer than the radius conflicts only where its distance is at least ``rate`` x ``window_m``
    lower than the largest distance over the ``window_m`` of path before it (a path parallel to
    a wall, whose distance stays the same up to the readings' scatter, never conflicts; a wall
    ahead, or one the path turns toward at more than asin(rate), does; so does a surface that
    comes into reach from nowhere). NaN is a conflict. ``rate`` 0: :func:`free_length`."""
    if rate <= 0 or not len(distances):
        return free_length(distances, lengths, radius_m)
    if np.isnan(distances[0]):
        return 0.0
    d = np.asarray(distances, dtype=np.float64)
    L = np.asarray(lengths, dtype=np.float64)
    need = min(radius_m, float(d[0]))
    spacing = float(L[1] - L[0]) if len(L) > 1 else window_m
    m = max(1, int(round(window_m / max(spacing, 1e-9))))
    before = np.full(len(d), -np.inf)  # the largest distance over the window before each sample
    for k in range(1, m + 1):
        before[k:] = np.fmax(before[k:], d[:-k])
    with np.errstate(invalid="ignore"):
        bad = np.isnan(d) | ((d < need) & (d <= before - rate * window_m))
    bad[0] = False
    idx = np.nonzero(bad)[0]
    if not len(idx):
        return None
    return float(L[idx[0] - 1])  # clear up to the sample before the first conflict


def shorter_free(a: Optional[float], b: Optional[float]) -> Optional[float]:
    """The shorter of two free lengths (None: clear)."""
    return b if a is None else a if b is None else min(a, b)
