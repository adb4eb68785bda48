"""The Crazyflie hover-setpoint response: first-order tracking with limits.

``send_hover_setpoint(vx, vy, yawrate, z)`` commands body-frame forward/left velocity, yaw rate
and an absolute height; the on-board controllers track them. We model each tracked quantity as
a first-order lag (exact exponential update per physics step) after clamping the command to
the limits, and integrate the pose with the trapezoidal rule. Roll and pitch follow from the
acceleration a quadrotor needs (tilt = atan(a / g)), so the camera tilts when the body
accelerates, as on the real vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mononav_core.geometry import make_transform
from mononav_core.types import Setpoint
from scipy.spatial.transform import Rotation

from .params import DynamicsParams

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class BodyState:
    """True kinematic state. Velocities are in the body frame (FLU), yaw about world z."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    yaw_rad: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0

    @property
    def position_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])

    def T_world_body(self) -> np.ndarray:
        R = Rotation.from_euler("ZYX", [self.yaw_rad, self.pitch_rad, self.roll_rad]).as_matrix()
        return make_transform(R, (self.x_m, self.y_m, self.z_m))


def _blend(tau_s: float, dt: float) -> float:
    """Fraction of the gap to the command closed in ``dt`` by a first-order lag."""
    return 1.0 if tau_s <= 0 else 1.0 - math.exp(-dt / tau_s)


class HoverDynamics:
    def __init__(self, params: DynamicsParams):
        self.p = params

    def clamp(self, sp: Setpoint) -> tuple[float, float, float, float]:
        p = self.p
        vx, vy = float(sp.vx_m_s), float(sp.vy_m_s)
        speed = math.hypot(vx, vy)
        if speed > p.max_speed_m_s:
            vx, vy = vx * p.max_speed_m_s / speed, vy * p.max_speed_m_s / speed
        r_max = math.radians(p.max_yaw_rate_deg_s)
        r = min(max(float(sp.yaw_rate_rad_s), -r_max), r_max)
        z = min(max(float(sp.height_m), p.min_height_m), p.max_height_m)
        return vx, vy, r, z

    def step(self, s: BodyState, command: tuple[float, float, float, float], dt: float) -> BodyState:
        """Advance ``s`` by ``dt`` under a clamped command (vx, vy, yaw rate, height)."""
        p = self.p
        vx_c, vy_c, r_c, z_c = command
        av = _blend(p.velocity_time_constant_s, dt)
        vx = s.vx_m_s + av * (vx_c - s.vx_m_s)
        vy = s.vy_m_s + av * (vy_c - s.vy_m_s)
        r = s.yaw_rate_rad_s + _blend(p.yaw_rate_time_constant_s, dt) * (r_c - s.yaw_rate_rad_s)
        z_target = s.z_m + _blend(p.height_time_constant_s, dt) * (z_c - s.z_m)
        dz_max = p.max_vertical_speed_m_s * dt
        z = s.z_m + min(max(z_target - s.z_m, -dz_max), dz_max)
        yaw = s.yaw_rad + 0.5 * dt * (s.yaw_rate_rad_s + r)
        c0, s0 = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        c1, s1 = math.cos(yaw), math.sin(yaw)
        x = s.x_m + 0.5 * dt * ((c0 * s.vx_m_s - s0 * s.vy_m_s) + (c1 * vx - s1 * vy))
        y = s.y_m + 0.5 * dt * ((s0 * s.vx_m_s + c0 * s.vy_m_s) + (s1 * vx + c1 * vy))
        roll = pitch = 0.0
        if p.tilt_with_acceleration:
            # Body-frame acceleration including the turn's centripetal part (omega x v).
            ax = (vx - s.vx_m_s) / dt - r * vy
            ay = (vy - s.vy_m_s) / dt + r * vx
            limit = math.radians(p.max_tilt_deg)
            pitch = min(max(math.atan2(ax, GRAVITY_M_S2), -limit), limit)  # nose down to speed up
            roll = min(max(-math.atan2(ay, GRAVITY_M_S2), -limit), limit)  # left side down to go left
        return BodyState(x, y, z, yaw, vx, vy, (z - s.z_m) / dt, r, roll, pitch)

    @staticmethod
    def stopped(s: BodyState) -> BodyState:
        return replace(s, vx_m_s=0.0, vy_m_s=0.0, vz_m_s=0.0, yaw_rate_rad_s=0.0, roll_rad=0.0, pitch_rad=0.0)
