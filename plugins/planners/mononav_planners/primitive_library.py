"""The MonoNav motion-primitive library, generated once in the body frame.

A primitive flies forward at speed V with yaw rate ``A sin(pi t / T)`` for ``0 <= t <= T``
(MonoNav, Simon & Majumdar 2023). Its heading is the closed form
``psi(t) = (A T / pi) (1 - cos(pi t / T))``; positions are the integral of
``V (cos psi, sin psi)``, which has no elementary closed form on a partial interval, so it
is computed with Gauss-Legendre quadrature (the integrand is entire, so 24 nodes per sample
interval are exact to rounding). After the flown part a straight extension at the final
heading is appended: it is checked for collisions but never flown (the original used 1.0 m
"to encourage foresight").

The flown command is a schedule of piecewise-constant yaw-rate setpoints; each is the
*average* of ``A sin(pi t / T)`` over its interval, so the heading at every setpoint boundary
equals the closed form exactly and the flown path stays within millimetres of the checked one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(24)


def heading_rad(amplitude_rad_s, duration_s: float, t_s) -> np.ndarray:
    """Closed-form heading psi(t) = (A T / pi)(1 - cos(pi t / T)) relative to the start."""
    amplitude = np.asarray(amplitude_rad_s, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    return amplitude * duration_s / np.pi * (1.0 - np.cos(np.pi * t / duration_s))


def yaw_rate_rad_s(amplitude_rad_s, duration_s: float, t_s) -> np.ndarray:
    """The commanded profile A sin(pi t / T)."""
    return np.asarray(amplitude_rad_s, dtype=np.float64) * np.sin(np.pi * np.asarray(t_s, dtype=np.float64) / duration_s)


def positions_body_m(amplitude_rad_s: float, speed_m_s: float, duration_s: float, t_s) -> np.ndarray:
    """(N, 2) body-frame xy positions at the increasing times ``t_s`` (starting at any t >= 0).

    Integrates V (cos psi, sin psi) interval by interval from t = 0 and accumulates.
    """
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    if np.any(np.diff(t) < 0) or (len(t) and t[0] < 0):
        raise ValueError("sample times must be non-negative and increasing")
    edges = np.concatenate([[0.0], t])
    lo, hi = edges[:-1], edges[1:]
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    # (intervals, nodes) quadrature abscissae.
    s = mid[:, None] + half[:, None] * _GAUSS_NODES[None, :]
    psi = heading_rad(amplitude_rad_s, duration_s, s)
    dx = speed_m_s * half * (np.cos(psi) @ _GAUSS_WEIGHTS)
    dy = speed_m_s * half * (np.sin(psi) @ _GAUSS_WEIGHTS)
    return np.stack([np.cumsum(dx), np.cumsum(dy)], axis=1)


def average_yaw_rates_rad_s(amplitude_rad_s: float, duration_s: float, boundaries_s: np.ndarray) -> np.ndarray:
    """Average of A sin(pi t / T) over each interval: the heading change divided by its length."""
    b = np.asarray(boundaries_s, dtype=np.float64)
    psi = heading_rad(amplitude_rad_s, duration_s, b)
    return np.diff(psi) / np.diff(b)


@dataclass(frozen=True)
class PrimitiveLibrary:
    """K primitives in the body frame (FLU, start at the origin heading +x, z = 0).

    ``points_body_m``: (K, M, 3) checked points; the first ``flown_points`` are the flown part
    at ``sample_times_s`` (t = 0 .. T), the rest the straight extension.
    ``setpoint_durations_s``: (S,) schedule shared by all primitives;
    ``setpoint_yaw_rates_rad_s``: (K, S) the averaged yaw rate of each interval.
    """

    amplitudes_rad_s: np.ndarray
    speed_m_s: float
    duration_s: float
    sample_times_s: np.ndarray
    points_body_m: np.ndarray
    flown_points: int
    setpoint_durations_s: np.ndarray
    setpoint_yaw_rates_rad_s: np.ndarray

    @property
    def count(self) -> int:
        return int(len(self.amplitudes_rad_s))

    @property
    def straight_index(self) -> int:
        """Index of the zero-amplitude primitive (the library has an odd count, so it exists)."""
        return int(np.argmin(np.abs(self.amplitudes_rad_s)))

    @property
    def final_headings_rad(self) -> np.ndarray:
        return heading_rad(self.amplitudes_rad_s, self.duration_s, self.duration_s)


def build_library(
    speed_m_s: float,
    max_yaw_rate_rad_s: float,
    duration_s: float,
    amplitude_count: int,
    samples_per_primitive: int,
    extension_m: float,
    extension_samples: int,
    setpoint_rate_hz: float,
) -> PrimitiveLibrary:
    """Generate the library (validated parameters are assumed; see the planner's Params)."""
    if amplitude_count % 2 != 1:
        raise ValueError(f"amplitude_count must be odd so the straight primitive exists, got {amplitude_count}")
    amplitudes = np.linspace(-max_yaw_rate_rad_s, max_yaw_rate_rad_s, amplitude_count) if amplitude_count > 1 else np.zeros(1)
    amplitudes[amplitude_count // 2] = 0.0  # exact zero, not a rounding residue
    times = np.linspace(0.0, duration_s, samples_per_primitive)
    extension_d = extension_m * np.arange(1, extension_samples + 1) / max(extension_samples, 1)
    setpoint_count = max(1, int(round(duration_s * setpoint_rate_hz)))
    boundaries = np.linspace(0.0, duration_s, setpoint_count + 1)

    points = np.zeros((amplitude_count, samples_per_primitive + extension_samples, 3))
    yaw_rates = np.zeros((amplitude_count, setpoint_count))
    for k, amplitude in enumerate(amplitudes):
        xy = positions_body_m(amplitude, speed_m_s, duration_s, times)
        points[k, :samples_per_primitive, :2] = xy
        if extension_samples:
            psi_end = float(heading_rad(amplitude, duration_s, duration_s))
            direction = np.array([np.cos(psi_end), np.sin(psi_end)])
            points[k, samples_per_primitive:, :2] = xy[-1] + extension_d[:, None] * direction
        yaw_rates[k] = average_yaw_rates_rad_s(amplitude, duration_s, boundaries)
    return PrimitiveLibrary(
        amplitudes_rad_s=amplitudes,
        speed_m_s=float(speed_m_s),
        duration_s=float(duration_s),
        sample_times_s=times,
        points_body_m=points,
        flown_points=int(samples_per_primitive),
        setpoint_durations_s=np.diff(boundaries),
        setpoint_yaw_rates_rad_s=yaw_rates,
    )
