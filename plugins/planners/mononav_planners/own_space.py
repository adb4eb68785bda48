"""The space the vehicle itself has occupied, which counts as seen even where the camera never looked.

A forward camera does not see beside, below or behind the vehicle, so the start of every query
and the path just flown are usually unobserved; the vehicle's body was there, so that space is
free. :class:`FlownPath` keeps the positions the planner was asked to plan from (one per
replan); joined into a polyline they approximate the flown path (the vehicle flew each plan's
setpoints between two replans). :class:`OwnSpace` is that polyline and the current start,
thickened by a radius, in planning coordinates.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from mononav_core.types import VehicleState

# Positions kept (one per replan: over an hour of flight at 1 Hz); older ones are dropped.
MAX_POSITIONS = 4096
# A new position closer than this to the last one adds nothing.
MIN_STEP_M = 1e-3


class FlownPath:
    """Positions of the states planned from, in order; restarted when time runs backwards (a new run)."""

    def __init__(self):
        self._positions: list[np.ndarray] = []
        self._last_time_s: Optional[float] = None

    def record(self, state: VehicleState) -> None:
        t = float(state.time_s)
        if self._last_time_s is not None and t < self._last_time_s:
            self._positions = []
        self._last_time_s = t
        p = np.asarray(state.position_m, dtype=np.float64).copy()
        if self._positions and np.linalg.norm(p - self._positions[-1]) < MIN_STEP_M:
            return
        self._positions.append(p)
        if len(self._positions) > MAX_POSITIONS:
            del self._positions[: len(self._positions) - MAX_POSITIONS]

    def positions(self) -> np.ndarray:
        return np.array(self._positions).reshape(-1, 3)

    def own_space(self, start_q: np.ndarray, radius_m: float, lower: np.ndarray, upper: np.ndarray) -> "OwnSpace":
        """The flown polyline and ``start_q`` (planning coordinates: the first ``len(start_q)`` world
        axes), keeping only the segments that come within ``radius_m`` of the box [lower, upper]."""
        dims = len(start_q)
        start = np.asarray(start_q, dtype=np.float64)
        points = self.positions()[:, :dims]
        segments = [np.stack([start, start])]
        if len(points) == 1:
            segments.append(np.stack([points[0], points[0]]))
        elif len(points) > 1:
            pairs = np.stack([points[:-1], points[1:]], axis=1)
            lo, hi = pairs.min(axis=1), pairs.max(axis=1)
            near = np.all((hi >= np.asarray(lower) - radius_m) & (lo <= np.asarray(upper) + radius_m), axis=1)
            segments.extend(pairs[near])
        return OwnSpace(np.array(segments), radius_m)


class OwnSpace:
    """Points within ``radius_m`` of segments (K, 2, dims)."""

    def __init__(self, segments: np.ndarray, radius_m: float):
        self.segments = np.asarray(segments, dtype=np.float64)
        self.radius_m = float(radius_m)
        # Plain Python copies for the per-state test (called once per OMPL state check).
        self._list = [(a.tolist(), (b - a).tolist(), float(np.dot(b - a, b - a))) for a, b in self.segments]
        self._r2 = self.radius_m**2

    def contains(self, q: np.ndarray) -> np.ndarray:
        """(N, dims) points -> (N,) bool."""
        q = np.asarray(q, dtype=np.float64).reshape(len(q), -1)
        a, b = self.segments[:, 0], self.segments[:, 1]
        ab = b - a
        length2 = np.einsum("kd,kd->k", ab, ab)
        t = np.einsum("nkd,kd->nk", q[:, None, :] - a[None], ab) / np.where(length2 > 0, length2, 1.0)
        t = np.clip(t, 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]
        d2 = np.sum((q[:, None, :] - closest) ** 2, axis=-1)
        return np.any(d2 <= self._r2 + 1e-12, axis=1)

    def contains_one(self, q) -> bool:
        """One point (a sequence of dims floats), without numpy overhead."""
        r2 = self._r2 + 1e-12
        dims = len(q)
        for a, ab, length2 in self._list:
            w = [q[i] - a[i] for i in range(dims)]
            t = 0.0
            if length2 > 0:
                t = min(1.0, max(0.0, sum(w[i] * ab[i] for i in range(dims)) / length2))
            if sum((w[i] - t * ab[i]) ** 2 for i in range(dims)) <= r2:
                return True
        return False

