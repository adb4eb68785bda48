"""Our setpoint -> the arguments of cflib's ``send_hover_setpoint(vx, vy, yawrate, zdistance)``.

Our yaw rate is rad/s, counter-clockwise seen from above (turning left). cflib takes deg/s;
its sign convention changed: releases whose commander defines ``TYPE_HOVER_LEGACY`` (0.1.34
is installed here) send a positive yawrate as a counter-clockwise turn on every firmware (they
negate it in the legacy type-5 packet, whose firmware decoder negates it again, and send it
as is in the type-10 packet), while older releases sent it raw to the legacy decoder, so
positive meant clockwise. ``cflib_ccw_sign`` is +1 or -1 accordingly (see
``commander.cflib_yawrate_sign``).

Tracking calibration (issue 16, "the checked path is the flown path"). The original MonoNav
multiplied the commanded yaw rate by 1.25 and added a lateral velocity toward the turn of
0.015 m/s per deg/s (config.yml: ``yvel = -yawrate * 0.015``, ``yawrate = yawrate * 1.25``,
written for the old clockwise-positive yawrate), "tuned for Crazyflie". Sent to a vehicle that
tracks its commands exactly, those commands fly up to 0.41 m away from the path the planner
checked (A = 0.7 rad/s primitive). We read the gains as what they are: a measured model of how
the airframe *responds* to hover commands, :class:`TrackingCalibration`::

    yaw_rate_flown = yawrate_commanded / yawrate_gain
    vy_flown       = vy_commanded - yvel_gain * yaw_rate_flown_deg_s

and :func:`hover_command` is its exact inverse, so the motion the calibrated airframe flies is
the planned setpoint, hence the checked path (tested by integrating both). The gains are
therefore a claim about the airframe: ``yawrate_gain: 1, yvel_gain: 0`` (no compensation) is the
right calibration for a vehicle that tracks its commands; docs/crazyflie.md says how to measure
them.

Command limits (issue 14, D23): a non-finite setpoint is refused (ValueError, before anything is
sent), and the command is clamped to :class:`CommandLimits`, the declared envelope of the
vehicle (``clamped`` says when; a clamped command no longer flies the checked path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class HoverCommand:
    """Arguments of ``send_hover_setpoint``: body velocities (m/s), cflib yawrate (deg/s), height (m).

    ``clamped``: True when a limit of :class:`CommandLimits` cut the command."""

    vx_m_s: float
    vy_m_s: float
    yawrate_deg_s: float
    height_m: float
    clamped: bool = False

    def args(self) -> tuple[float, float, float, float]:
        return (self.vx_m_s, self.vy_m_s, self.yawrate_deg_s, self.height_m)


@dataclass(frozen=True)
class TrackingCalibration:
    """How the airframe responds to hover commands (see the module docstring).

    ``yawrate_gain``: commanded / flown yaw rate (> 0). ``yvel_gain``: lateral velocity (m/s,
    toward the turn) that the airframe loses per deg/s of yaw rate while turning."""

    yvel_gain: float = 0.015
    yawrate_gain: float = 1.25

    def __post_init__(self):
        if not (math.isfinite(self.yvel_gain) and math.isfinite(self.yawrate_gain) and self.yawrate_gain > 0):
            raise ValueError(f"tracking calibration needs finite gains and yawrate_gain > 0, got {self}")

    def flown(self, vx_m_s: float, vy_m_s: float, yaw_rate_ccw_deg_s: float) -> tuple[float, float, float]:
        """The body motion (vx, vy m/s, yaw rate rad/s ccw) the calibrated airframe flies for a
        command (counter-clockwise deg/s, before the cflib sign)."""
        yaw_rate_flown_deg_s = yaw_rate_ccw_deg_s / self.yawrate_gain
        return vx_m_s, vy_m_s - self.yvel_gain * yaw_rate_flown_deg_s, math.radians(yaw_rate_flown_deg_s)


IDEAL_TRACKING = TrackingCalibration(yvel_gain=0.0, yawrate_gain=1.0)


@dataclass(frozen=True)
class CommandLimits:
    """The declared command envelope: |vx|, |vy| <= max_speed_m_s, |yawrate| <= max_yawrate_deg_s,
    height in [0, max_height_m]."""

    max_speed_m_s: float = 1.0
    max_yawrate_deg_s: float = 200.0
    max_height_m: float = 3.0

    def __post_init__(self):
        values = (self.max_speed_m_s, self.max_yawrate_deg_s, self.max_height_m)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError(f"command limits must be finite and > 0, got {self}")


def _clamp(value: float, limit: float, low: float | None = None) -> tuple[float, bool]:
    lo = -limit if low is None else low
    out = min(max(value, lo), limit)
    return out, out != value


def hover_command(
    vx_m_s: float,
    vy_m_s: float,
    yaw_rate_rad_s: float,
    height_m: float,
    yvel_gain: float = 0.015,
    yawrate_gain: float = 1.25,
    cflib_ccw_sign: int = 1,
    limits: CommandLimits = CommandLimits(),
) -> HoverCommand:
    """The command that makes the calibrated airframe fly this setpoint, in cflib's units and
    sign, clamped to ``limits``. Raises ValueError for a non-finite input (nothing may reach cflib)."""
    values = {"vx_m_s": vx_m_s, "vy_m_s": vy_m_s, "yaw_rate_rad_s": yaw_rate_rad_s, "height_m": height_m}
    bad = [f"{k}={v!r}" for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise ValueError(f"refusing a non-finite Crazyflie setpoint ({', '.join(bad)}); nothing was sent")
    calibration = TrackingCalibration(float(yvel_gain), float(yawrate_gain))
    yaw_rate_ccw_deg_s = math.degrees(yaw_rate_rad_s)
    # Inverse of TrackingCalibration.flown: the flown yaw rate is the planned one.
    vy = vy_m_s + calibration.yvel_gain * yaw_rate_ccw_deg_s
    yawrate_ccw = calibration.yawrate_gain * yaw_rate_ccw_deg_s
    vx, cut_x = _clamp(float(vx_m_s), limits.max_speed_m_s)
    vy, cut_y = _clamp(float(vy), limits.max_speed_m_s)
    yawrate_ccw, cut_w = _clamp(float(yawrate_ccw), limits.max_yawrate_deg_s)
    z, cut_z = _clamp(float(height_m), limits.max_height_m, low=0.0)
    return HoverCommand(vx, vy, float(cflib_ccw_sign * yawrate_ccw), z, clamped=cut_x or cut_y or cut_w or cut_z)


def hover_at(height_m: float, limits: CommandLimits = CommandLimits()) -> HoverCommand:
    """Hold position at ``height_m`` (refused when not finite, clamped to the limits)."""
    return hover_command(0.0, 0.0, 0.0, height_m, 0.0, 1.0, 1, limits)
