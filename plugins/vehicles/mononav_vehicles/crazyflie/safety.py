"""Flight-safety monitors: each answers "must we land now, and why?" or None.

Checked by the vehicle at every step of ``apply`` (and while hovering); the first reason wins
and ends the autonomous flight with ``StepEvents(must_land=True, message=reason)``.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


class BatteryMonitor:
    """Low battery: the voltage stayed below ``min_v`` for ``duration_s`` (a LiPo sags under load)."""

    def __init__(self, min_v: float, duration_s: float):
        self.min_v = float(min_v)
        self.duration_s = float(duration_s)
        self._low_since: Optional[float] = None

    def update(self, battery_v: Optional[float], now_s: float) -> Optional[str]:
        if self.min_v <= 0 or battery_v is None:
            return None
        if battery_v >= self.min_v:
            self._low_since = None
            return None
        if self._low_since is None:
            self._low_since = now_s
        if now_s - self._low_since >= self.duration_s:
            return f"battery low: {battery_v:.2f} V below {self.min_v:.2f} V for {now_s - self._low_since:.1f} s"
        return None


class Geofence:
    """The state estimate must stay inside the world box [``min_m``, ``max_m``] (None disables)."""

    def __init__(self, min_m: Optional[Sequence[float]], max_m: Optional[Sequence[float]]):
        self.min_m = None if min_m is None else np.asarray(min_m, dtype=float)
        self.max_m = None if max_m is None else np.asarray(max_m, dtype=float)

    def check_body(self, T_world_body: np.ndarray, horizontal_only: bool = False) -> Optional[str]:
        """``check`` of the body's position; ``horizontal_only`` (a dry run: carried by hand or
        sitting on the floor) holds the height inside the box, so only x and y can leave it."""
        position = np.array(T_world_body[:3, 3], dtype=float)
        if horizontal_only and self.min_m is not None:
            position[2] = np.clip(position[2], self.min_m[2], self.max_m[2])
        return self.check(position)

    def check(self, position_m: np.ndarray) -> Optional[str]:
        if self.min_m is None:
            return None
        p = np.asarray(position_m, dtype=float)
        if np.all(p >= self.min_m) and np.all(p <= self.max_m):
            return None
        return (
            f"geofence exit: estimate ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m outside the box "
            f"{self.min_m.tolist()} .. {self.max_m.tolist()}"
        )


def staleness(what: str, last_s: Optional[float], since_s: float, now_s: float, timeout_s: float) -> Optional[str]:
    """``what`` timed out: nothing new for ``timeout_s`` (counting from ``since_s`` if never seen)."""
    reference = last_s if last_s is not None else since_s
    age = now_s - reference
    if age > timeout_s:
        return f"{what} timeout: nothing new for {age:.2f} s (limit {timeout_s:g} s)"
    return None


def camera_timeout(frames, flight_start_s: float, now_s: float, timeout_s: float) -> Optional[str]:
    """The camera's ``staleness`` (``frames``: a reader with ``latest()``; None: no camera, no reason)."""
    if frames is None:
        return None
    captured = frames.latest()
    return staleness("camera", captured.time_s if captured else None, flight_start_s, now_s, timeout_s)
