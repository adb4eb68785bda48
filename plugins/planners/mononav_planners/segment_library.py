"""Segments for sequence search: setpoint schedules and the exact path they fly.

A segment is a schedule of S piecewise-constant hover setpoints (forward speed, yaw rate) of
equal length; the library holds several speeds, each with the paper's sinusoidal yaw-rate family
``A sin(pi t / T)`` (the yaw rate of each interval is its average, as in
:mod:`primitive_library`), plus yaw-in-place segments (zero speed, constant yaw rate).

The checked points are NOT a separate model of the motion: they are the closed-form integral of
the very setpoints that will be sent (constant speed v and yaw rate w over each interval give an
arc), taken at every setpoint boundary. Under ideal tracking the flown path therefore passes
through every checked point, and between two of them it stays within half the spacing
(``max_step_m / 2``) of one, which the planner adds to the clearance it asks for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .primitive_library import average_yaw_rates_rad_s

# Yaw rates below this integrate as straight lines (avoids v / w with w ~ 0).
_STRAIGHT_RATE = 1e-9


def integrate_schedule(vx_m_s: np.ndarray, yaw_rates_rad_s: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """(K,) speeds and (K, S) yaw rates over (S,) durations -> (K, S + 1, 3) body-frame x, y, yaw
    at the setpoint boundaries, from the origin heading +x (exact arcs, no quadrature)."""
    v = np.asarray(vx_m_s, dtype=np.float64)[:, None]
    w = np.asarray(yaw_rates_rad_s, dtype=np.float64)
    dt = np.asarray(durations_s, dtype=np.float64)[None, :]
    K, S = w.shape
    psi = np.concatenate([np.zeros((K, 1)), np.cumsum(w * dt, axis=1)], axis=1)
    p0, p1 = psi[:, :-1], psi[:, 1:]
    turning = np.abs(w) > _STRAIGHT_RATE
    safe_w = np.where(turning, w, 1.0)
    dx = np.where(turning, v * (np.sin(p1) - np.sin(p0)) / safe_w, v * dt * np.cos(p0))
    dy = np.where(turning, v * (np.cos(p0) - np.cos(p1)) / safe_w, v * dt * np.sin(p0))
    out = np.zeros((K, S + 1, 3))
    out[:, 1:, 0] = np.cumsum(dx, axis=1)
    out[:, 1:, 1] = np.cumsum(dy, axis=1)
    out[:, :, 2] = psi
    return out


@dataclass(frozen=True)
class SegmentLibrary:
    """K segments in the body frame (FLU, start at the origin heading +x).

    ``speeds_m_s`` (K,), ``yaw_rates_rad_s`` (K, S) over the shared ``durations_s`` (S,);
    ``poses_body`` (K, S + 1, 3): x, y, yaw at every setpoint boundary (index 0 is the origin);
    ``kinds`` (K,) str: 'move' or 'yaw'.
    """

    speeds_m_s: np.ndarray
    yaw_rates_rad_s: np.ndarray
    durations_s: np.ndarray
    poses_body: np.ndarray
    kinds: tuple[str, ...]

    @property
    def count(self) -> int:
        return int(len(self.speeds_m_s))

    @property
    def duration_s(self) -> float:
        return float(self.durations_s.sum())

    @property
    def end_poses(self) -> np.ndarray:
        """(K, 3) x, y, yaw at the end of each segment."""
        return self.poses_body[:, -1]

    @property
    def max_step_m(self) -> float:
        """Largest distance flown between two consecutive checked points."""
        steps = np.linalg.norm(np.diff(self.poses_body[:, :, :2], axis=1), axis=2)
        return float(steps.max()) if steps.size else 0.0

    def label(self, k: int) -> str:
        if self.kinds[k] == "yaw":
            return f"yaw {float(self.yaw_rates_rad_s[k, 0]):+.2f} rad/s"
        peak = float(np.abs(self.yaw_rates_rad_s[k]).max()) * float(np.sign(self.yaw_rates_rad_s[k].sum()))
        return f"move {float(self.speeds_m_s[k]):.2f} m/s, yaw peak {peak:+.2f} rad/s"


def build_segment_library(
    speeds_m_s,
    max_yaw_rate_rad_s: float,
    amplitude_count: int,
    yaw_in_place_rate_rad_s: float,
    duration_s: float,
    setpoint_rate_hz: float,
) -> SegmentLibrary:
    """Every speed x every amplitude in [-A_max, A_max] (odd count: straight included), then
    yaw in place to the right and to the left when ``yaw_in_place_rate_rad_s`` > 0."""
    S = max(1, int(round(duration_s * setpoint_rate_hz)))
    boundaries = np.linspace(0.0, duration_s, S + 1)
    if amplitude_count > 1:
        amplitudes = np.linspace(-max_yaw_rate_rad_s, max_yaw_rate_rad_s, amplitude_count)
        amplitudes[amplitude_count // 2] = 0.0
    else:
        amplitudes = np.zeros(1)
    speeds, rates, kinds = [], [], []
    for v in speeds_m_s:
        for a in amplitudes:
            speeds.append(float(v))
            rates.append(average_yaw_rates_rad_s(float(a), duration_s, boundaries))
            kinds.append("move")
    if yaw_in_place_rate_rad_s > 0:
        for sign in (-1.0, 1.0):
            speeds.append(0.0)
            rates.append(np.full(S, sign * yaw_in_place_rate_rad_s))
            kinds.append("yaw")
    speeds_a = np.array(speeds)
    rates_a = np.array(rates).reshape(len(speeds), S)
    durations = np.diff(boundaries)
    return SegmentLibrary(speeds_a, rates_a, durations, integrate_schedule(speeds_a, rates_a, durations), tuple(kinds))
