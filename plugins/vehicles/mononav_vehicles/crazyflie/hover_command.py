"""Our setpoint -> the arguments of cflib's ``send_hover_setpoint(vx, vy, yawrate, zdistance)``.

Our yaw rate is rad/s, counter-clockwise seen from above (turning left). cflib takes deg/s;
its sign convention changed: releases whose commander defines ``TYPE_HOVER_LEGACY`` (0.1.34
is installed here) send a positive yawrate as a counter-clockwise turn on every firmware (they
negate it in the legacy type-5 packet, whose firmware decoder negates it again, and send it
as is in the type-10 packet), while older releases sent it raw to the legacy decoder, so
positive meant clockwise. ``cflib_ccw_sign`` is +1 or -1 accordingly (see
``commander.cflib_yawrate_sign``).

The original MonoNav compensated the open-loop turns with two gains "tuned for Crazyflie"
(config.yml: ``yvel = -yawrate * 0.015``, ``yawrate = yawrate * 1.25``, written for the old
clockwise-positive yawrate): a lateral velocity toward the turn of 0.015 m/s per deg/s of
commanded yaw rate, and the yaw rate scaled by 1.25. In our counter-clockwise convention
that is ``vy += yvel_gain * yaw_rate_deg_s`` and ``yaw_rate_deg_s *= yawrate_gain``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class HoverCommand:
    """Arguments of ``send_hover_setpoint``: body velocities (m/s), cflib yawrate (deg/s), height (m)."""

    vx_m_s: float
    vy_m_s: float
    yawrate_deg_s: float
    height_m: float

    def args(self) -> tuple[float, float, float, float]:
        return (self.vx_m_s, self.vy_m_s, self.yawrate_deg_s, self.height_m)


def hover_command(
    vx_m_s: float,
    vy_m_s: float,
    yaw_rate_rad_s: float,
    height_m: float,
    yvel_gain: float = 0.015,
    yawrate_gain: float = 1.25,
    cflib_ccw_sign: int = 1,
) -> HoverCommand:
    """Apply the compensation gains and convert to cflib's units and sign."""
    yaw_rate_ccw_deg_s = math.degrees(yaw_rate_rad_s)
    vy = vy_m_s + yvel_gain * yaw_rate_ccw_deg_s
    yawrate = cflib_ccw_sign * yawrate_gain * yaw_rate_ccw_deg_s
    return HoverCommand(float(vx_m_s), float(vy), float(yawrate), float(height_m))


def hover_at(height_m: float) -> HoverCommand:
    """Hold position at ``height_m``."""
    return HoverCommand(0.0, 0.0, 0.0, float(height_m))
