"""Manual override: the keys and the primitives they fly.

As the original MonoNav: ``w`` straight, ``a`` the left-most primitive, ``d`` the right-most,
``g`` start autonomy, ``c`` stop and land, ``q`` emergency stop (motors off at once). A manual
primitive is the original's sinusoidal yaw-rate profile, yaw_rate(t) = A sin(pi t / T) at
forward speed V for T seconds (utils/generate_primitives.py: V = 0.5 m/s, A = 0.7 rad/s,
T = 1 s), flown instead of the planner's setpoints for its duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mononav_core.types import Setpoint

KEY_BINDINGS = {
    "w": "straight",
    "a": "left",
    "d": "right",
    "g": "autonomy",
    "c": "stop",
    "q": "emergency",
}

# Yaw-rate amplitude sign per manual primitive (counter-clockwise positive = left).
PRIMITIVE_DIRECTION = {"straight": 0.0, "left": 1.0, "right": -1.0}


@dataclass(frozen=True)
class ManualPrimitive:
    """One manual primitive started at ``start_s`` (vehicle clock)."""

    name: str
    start_s: float
    speed_m_s: float
    yaw_rate_amplitude_rad_s: float  # signed: > 0 turns left
    duration_s: float
    height_m: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def active(self, now_s: float) -> bool:
        return self.start_s <= now_s < self.end_s

    def setpoint_at(self, now_s: float) -> Setpoint:
        t = min(max(now_s - self.start_s, 0.0), self.duration_s)
        yaw_rate = self.yaw_rate_amplitude_rad_s * math.sin(math.pi * t / self.duration_s)
        return Setpoint(self.speed_m_s, 0.0, yaw_rate, self.height_m, max(self.end_s - now_s, 0.0))


def manual_primitive(name: str, start_s: float, speed_m_s: float, yaw_rate_rad_s: float,
                     duration_s: float, height_m: float) -> ManualPrimitive:
    """The primitive bound to ``name`` ('straight', 'left', 'right')."""
    if name not in PRIMITIVE_DIRECTION:
        raise ValueError(f"unknown manual primitive {name!r}; expected one of {sorted(PRIMITIVE_DIRECTION)}")
    return ManualPrimitive(name, start_s, speed_m_s, PRIMITIVE_DIRECTION[name] * yaw_rate_rad_s, duration_s, height_m)
