"""Turning a geometric path into hover setpoints for one replanning period.

The vehicle walks along the path at constant speed; at each setpoint boundary it should be at
the path point ``s = V t`` (arc length). Within one setpoint the commands are constant in the
body frame: forward and lateral velocity ``v`` and yaw rate ``w``, so the world displacement
over ``dt`` starting at heading ``psi`` is ``R(psi) M(w, dt) v`` with
``M = int_0^dt R(w t) dt``. The yaw rate turns the heading toward a look-ahead point on the
path (so the camera looks where the vehicle goes, capped at the maximum yaw rate) and ``v``
solves that equation exactly, so the flown boundary points are the path points. Lateral
velocity is only needed while the yaw rate is capped (sharp corners).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mononav_core.types import Setpoint


@dataclass(frozen=True)
class FollowedPath:
    """``setpoints`` and the positions at their boundaries, ``boundary_points_world_m`` (S+1, 3),
    the first being the start; ``arc_length_m`` of the path covered."""

    setpoints: tuple[Setpoint, ...]
    boundary_points_world_m: np.ndarray
    arc_length_m: float


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _integrated_rotation(w: float, dt: float) -> np.ndarray:
    """M(w, dt) = integral over [0, dt] of the 2D rotation by w t."""
    a = w * dt
    if abs(a) < 1e-9:
        return dt * np.eye(2)
    s, c = np.sin(a), np.cos(a)
    return np.array([[s, -(1 - c)], [1 - c, s]]) / w


class PolylinePath:
    """A polyline with arc-length lookup."""

    def __init__(self, points_world_m: np.ndarray):
        pts = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12])
        self.points = pts[keep]
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.cumulative = np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def length_m(self) -> float:
        return float(self.cumulative[-1])

    def at(self, s_m: float) -> np.ndarray:
        if len(self.points) == 1:
            return self.points[0].copy()
        s = min(max(s_m, 0.0), self.length_m)
        i = int(np.clip(np.searchsorted(self.cumulative, s, side="right") - 1, 0, len(self.points) - 2))
        span = self.cumulative[i + 1] - self.cumulative[i]
        t = 0.0 if span <= 0 else (s - self.cumulative[i]) / span
        return self.points[i] + t * (self.points[i + 1] - self.points[i])

    def remainder_after(self, s_m: float) -> np.ndarray:
        """Path vertices strictly beyond arc length ``s_m``."""
        return self.points[self.cumulative > s_m + 1e-9]


def follow_path(
    path_world_m: np.ndarray,
    start_yaw_rad: float,
    speed_m_s: float,
    duration_s: float,
    rate_hz: float,
    max_yaw_rate_rad_s: float,
    lookahead_m: float,
    fixed_height_m: float | None = None,
    turn_in_place_rad: float | None = None,
) -> FollowedPath:
    """Setpoints that fly ``path_world_m`` (starting at its first point) for up to ``duration_s``.

    The schedule is cut short when the path ends earlier. ``fixed_height_m``: the setpoint
    height (2D planning); None takes each boundary point's z (3D planning).
    ``turn_in_place_rad``: where the next step's direction of motion is more than this off the
    heading, yaw in place toward it first (setpoints without velocity, boundary points repeated),
    so the camera looks where the body goes instead of it sliding sideways out of view; the path
    flown is the same. None: never (the capped yaw rate is made up by lateral velocity).
    """
    path = PolylinePath(path_world_m)
    count = max(1, int(round(duration_s * rate_hz)))
    dt = duration_s / count
    step = speed_m_s * dt
    count = min(count, max(1, int(np.ceil(path.length_m / step - 1e-9))))
    position = path.at(0.0)
    psi = float(start_yaw_rad)
    boundary = [position.copy()]
    setpoints: list[Setpoint] = []
    s = 0.0
    while len(setpoints) < count:
        s_next = min(s + step, path.length_m)
        target = path.at(s_next)
        motion = target[:2] - position[:2]
        if turn_in_place_rad is not None and np.linalg.norm(motion) > 1e-9:
            error = _wrap(float(np.arctan2(motion[1], motion[0])) - psi)
            if abs(error) > turn_in_place_rad:
                w = float(np.clip(error / dt, -max_yaw_rate_rad_s, max_yaw_rate_rad_s))
                height = float(fixed_height_m) if fixed_height_m is not None else float(position[2])
                setpoints.append(Setpoint(0.0, 0.0, w, height, float(dt)))
                psi += w * dt
                boundary.append(position.copy())
                continue
        ahead = path.at(s_next + lookahead_m)
        direction = ahead[:2] - target[:2]
        if np.linalg.norm(direction) < 1e-9:  # at the end: face the last motion direction
            direction = target[:2] - position[:2]
        psi_target = np.arctan2(direction[1], direction[0]) if np.linalg.norm(direction) > 1e-9 else psi
        w = float(np.clip(_wrap(psi_target - psi) / dt, -max_yaw_rate_rad_s, max_yaw_rate_rad_s))
        c, si = np.cos(psi), np.sin(psi)
        d_body = np.array([[c, si], [-si, c]]) @ (target[:2] - position[:2])
        v = np.linalg.solve(_integrated_rotation(w, dt), d_body)
        height = float(fixed_height_m) if fixed_height_m is not None else float(target[2])
        setpoints.append(Setpoint(float(v[0]), float(v[1]), w, height, float(dt)))
        position = target
        psi += w * dt
        s = s_next
        boundary.append(position.copy())
    return FollowedPath(tuple(setpoints), np.array(boundary), float(s))
