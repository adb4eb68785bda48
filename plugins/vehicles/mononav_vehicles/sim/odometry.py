"""Drifting pose estimate, as a Crazyflie with a Flow deck produces it.

The estimate integrates measured body velocity (optical flow scaled by height: a per-run
scale error per axis plus white noise) with a measured yaw rate (gyro: a per-run bias plus
white noise); height comes from the range sensor (small white noise, no drift); roll and
pitch are taken as true (the IMU observes them well). Noise densities are per sqrt(Hz), so the
drift does not depend on the physics step.
"""

from __future__ import annotations

import math

import numpy as np

from .dynamics import BodyState
from .params import OdometryParams


class FlowOdometry:
    def __init__(self, params: OdometryParams, rng: np.random.Generator, start: BodyState):
        self.p = params
        self.rng = rng
        on = params.enabled
        self.scale = 1.0 + (rng.normal(0.0, params.velocity_scale_error_std, 2) if on else np.zeros(2))
        self.yaw_bias_rad_s = math.radians(rng.normal(0.0, params.yaw_rate_bias_std_deg_s)) if on else 0.0
        self.estimate = start
        self._measured = (0.0, 0.0, 0.0)

    def reset(self, state: BodyState) -> None:
        self.estimate = state
        self._measured = (state.vx_m_s, state.vy_m_s, state.yaw_rate_rad_s)

    def step(self, true: BodyState, dt: float) -> BodyState:
        """Integrate one physics step of measurements of the true state ``true``."""
        if not self.p.enabled:
            self.estimate = true
            return true
        p, rng = self.p, self.rng
        noise = rng.standard_normal(4)
        v_sigma = p.velocity_noise_density_m_s / math.sqrt(dt)
        r_sigma = math.radians(p.yaw_rate_noise_density_deg_s) / math.sqrt(dt)
        vx = true.vx_m_s * self.scale[0] + v_sigma * noise[0]
        vy = true.vy_m_s * self.scale[1] + v_sigma * noise[1]
        r = true.yaw_rate_rad_s + self.yaw_bias_rad_s + r_sigma * noise[2]
        e = self.estimate
        vx0, vy0, r0 = self._measured
        yaw = e.yaw_rad + 0.5 * dt * (r0 + r)
        c0, s0 = math.cos(e.yaw_rad), math.sin(e.yaw_rad)
        c1, s1 = math.cos(yaw), math.sin(yaw)
        x = e.x_m + 0.5 * dt * ((c0 * vx0 - s0 * vy0) + (c1 * vx - s1 * vy))
        y = e.y_m + 0.5 * dt * ((s0 * vx0 + c0 * vy0) + (s1 * vx + c1 * vy))
        z = true.z_m + p.height_noise_std_m * noise[3]
        self._measured = (vx, vy, r)
        # The reported velocity is the filtered one (scale error and bias, no white noise), as
        # the on-board Kalman filter reports it; the position integrates the raw measurements.
        self.estimate = BodyState(
            x, y, z, yaw, true.vx_m_s * self.scale[0], true.vy_m_s * self.scale[1], true.vz_m_s,
            true.yaw_rate_rad_s + self.yaw_bias_rad_s, true.roll_rad, true.pitch_rad,
        )
        return self.estimate
