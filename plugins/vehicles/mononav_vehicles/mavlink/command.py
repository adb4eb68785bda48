"""Our setpoint -> one SET_POSITION_TARGET_LOCAL_NED velocity command, and the tracking model.

What is sent (common.xml, SET_POSITION_TARGET_LOCAL_NED): body-frame velocity and yaw rate,
position, acceleration and yaw ignored: type_mask = X|Y|Z_IGNORE (1|2|4) | AX|AY|AZ_IGNORE
(64|128|256) | YAW_IGNORE (1024) = 1479 (0b0000010111000111; ArduPilot's Copter guided-mode
documentation lists the same value for "velocity and yaw rate"). The frame is the one each
autopilot reads as "velocity along the current heading": MAV_FRAME_BODY_OFFSET_NED (9) for
ArduPilot, MAV_FRAME_BODY_NED (8) for PX4. Body axes are FRD, so our left velocity and our
counter-clockwise yaw rate change sign (frames.py).

Height: a setpoint holds a height, MAVLink's velocity command does not, and the autopilots do not
take a position z mixed with velocity x, y. The vertical velocity is therefore a proportional
height hold on the estimate, ``vz_up = height_gain_per_s * (height_m - z)``, clamped to
``max_vertical_speed_m_s``.

Tracking model (checked == flown, issue 16). The planners check a setpoint as constant body
velocity (vx, vy) with constant yaw rate over its duration (an arc; ``fly_setpoints`` in
mononav_core.testing.planners). Unlike the Crazyflie's hover commands, which needed a measured
calibration to fly that arc, a velocity command in a body frame *is* that model: the autopilot
turns the body velocity into NED at the heading it has when the message arrives and holds it
until the next one, while its yaw controller tracks the yaw rate. Flown at ``setpoint_rate_hz``
R, the heading used lags the continuous arc by at most yaw_rate / R, which bends the flown path
off the checked one by at most ``heading_lag_bound_m``: 1.75 cm for the paper's sharpest
primitive (V 0.5 m/s, A 0.7 rad/s, T 1 s) at 20 Hz; the stand-in's model flies it 0.55 cm off
(test_mavlink_tracking.py), far inside the planners' clearance c = 0.5 m. No
gains are applied: what the planner checked is what is commanded. The autopilot's own velocity
and yaw loops (ArduPilot PSC_VELXY_*, ATC_RATE_Y_*; PX4 MPC_XY_VEL_*, MC_YAWRATE_*) add their
response lag on top; docs/mavlink.md says how to check it on your airframe.

Limits (issue 14, D23): a non-finite setpoint is refused (ValueError before anything is sent),
and the command is clamped to :class:`VelocityLimits` (``clamped`` says when).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import ccw_to_ned_yaw_rate, flu_to_frd_vector
from .modes import ARDUPILOT

# POSITION_TARGET_TYPEMASK bits (common.xml).
X_IGNORE, Y_IGNORE, Z_IGNORE = 1, 2, 4
VX_IGNORE, VY_IGNORE, VZ_IGNORE = 8, 16, 32
AX_IGNORE, AY_IGNORE, AZ_IGNORE = 64, 128, 256
FORCE_SET = 512
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048
TYPE_MASK_VELOCITY_YAW_RATE = X_IGNORE | Y_IGNORE | Z_IGNORE | AX_IGNORE | AY_IGNORE | AZ_IGNORE | YAW_IGNORE

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9


def setpoint_frame(autopilot: str) -> int:
    """The MAV_FRAME in which ``autopilot`` reads velocities along its current heading."""
    return MAV_FRAME_BODY_OFFSET_NED if autopilot == ARDUPILOT else MAV_FRAME_BODY_NED


@dataclass(frozen=True)
class VelocityLimits:
    """Command envelope: horizontal speed, |yaw rate|, |vertical speed|, height ceiling."""

    max_speed_m_s: float = 1.0
    max_yaw_rate_rad_s: float = math.radians(90.0)
    max_vertical_speed_m_s: float = 0.5
    max_height_m: float = 3.0

    def __post_init__(self):
        values = (self.max_speed_m_s, self.max_yaw_rate_rad_s, self.max_vertical_speed_m_s, self.max_height_m)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError(f"velocity limits must be finite and > 0, got {self}")


@dataclass(frozen=True)
class VelocityCommand:
    """One SET_POSITION_TARGET_LOCAL_NED's velocity fields: body FRD (m/s) and yaw rate about
    z down (rad/s). ``clamped``: a limit cut the command."""

    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float
    clamped: bool = False

    def fields(self, time_boot_ms: int, target_system: int, target_component: int, frame: int) -> tuple:
        """The message's arguments, in pymavlink's ``set_position_target_local_ned_send`` order."""
        return (int(time_boot_ms) & 0xFFFFFFFF, int(target_system), int(target_component), int(frame),
                TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, float(self.vx_m_s), float(self.vy_m_s),
                float(self.vz_m_s), 0.0, 0.0, 0.0, 0.0, float(self.yaw_rate_rad_s))


HOLD = VelocityCommand(0.0, 0.0, 0.0, 0.0)


def velocity_command(vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float, height_m: float, current_height_m: float,
                     height_gain_per_s: float = 1.0, limits: VelocityLimits = VelocityLimits()) -> VelocityCommand:
    """The command that flies our FLU setpoint (forward, left, ccw yaw rate, height) in MAVLink's
    FRD body frame, clamped to ``limits``. Raises ValueError for a non-finite input."""
    values = {"vx_m_s": vx_m_s, "vy_m_s": vy_m_s, "yaw_rate_rad_s": yaw_rate_rad_s, "height_m": height_m,
              "current_height_m": current_height_m}
    bad = [f"{k}={v!r}" for k, v in values.items() if not math.isfinite(float(v))]
    if bad:
        raise ValueError(f"refusing a non-finite MAVLink setpoint ({', '.join(bad)}); nothing was sent")
    clamped = False
    target = float(height_m)
    if target > limits.max_height_m:
        target, clamped = limits.max_height_m, True
    vx, vy = float(vx_m_s), float(vy_m_s)
    speed = math.hypot(vx, vy)
    if speed > limits.max_speed_m_s:
        scale = limits.max_speed_m_s / speed
        vx, vy, clamped = vx * scale, vy * scale, True
    vz_up = height_gain_per_s * (target - float(current_height_m))
    if abs(vz_up) > limits.max_vertical_speed_m_s:
        vz_up, clamped = math.copysign(limits.max_vertical_speed_m_s, vz_up), True
    w = float(yaw_rate_rad_s)
    if abs(w) > limits.max_yaw_rate_rad_s:
        w, clamped = math.copysign(limits.max_yaw_rate_rad_s, w), True
    frd = flu_to_frd_vector([vx, vy, vz_up])
    return VelocityCommand(float(frd[0]), float(frd[1]), float(frd[2]), ccw_to_ned_yaw_rate(w), clamped)


def heading_lag_bound_m(speed_m_s: float, yaw_rate_rad_s: float, duration_s: float, rate_hz: float) -> float:
    """Upper bound on how far a body-velocity stream at ``rate_hz`` flies off the continuous arc
    it samples: the velocity's direction lags by at most |w| / R, so the flown path is the arc
    rotated by at most that angle, i.e. within speed * (|w| / R) * duration of it."""
    return float(abs(speed_m_s) * abs(yaw_rate_rad_s) / float(rate_hz) * float(duration_s))


def flown_setpoint(command: VelocityCommand) -> np.ndarray:
    """(vx, vy, vz, yaw rate) in our FLU convention of a command (the inverse conversion)."""
    flu = flu_to_frd_vector([command.vx_m_s, command.vy_m_s, command.vz_m_s])  # the swap is its own inverse
    return np.array([flu[0], flu[1], flu[2], -command.yaw_rate_rad_s])
