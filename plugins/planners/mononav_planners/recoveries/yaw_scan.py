"""``yaw-scan``: yaw in place to look at the sides, then face the most open way (Nav2's Spin, for
mapping).

The camera sees about 62 degrees, so a blocked fan says nothing about an opening beside the
view. The first attempt of a blocked spell turns +75 degrees, then -150, then +75: both sides
come into view and the scan ends at the original heading, and the planner is asked again with
the sides mapped. If it is still blocked, the second attempt (``face_open``) turns toward the
heading, within the scanned range, along which the map shows the longest stretch of observed
space keeping the clearance c (ties go to the heading nearer the goal), so that a planner
whose candidates all start along the current heading (MonoNav's fan) can take the opening the
scan found. A hovering body does not move while it yaws, so both are safe wherever the vehicle
is not already in collision: they are refused when the current clearance is below the body
radius.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from pydantic import Field, field_validator

from mononav_core.interfaces import Params, Recovery, RecoveryRequest, SetpointLimits
from mononav_core.types import Plan, Setpoint, StopCode

from .motion import held_height, recovery_plan

# Stops a look at the sides can help with (not the loop's own endings).
SCAN_CODES = ("no_valid_path", "goal_unseen", "no_progress", "unknown", "collision_monitor")  # a goal inside the margin stays there


class YawScanParams(Params):
    """``recoveries: [{type: yaw-scan, ...}]``."""

    angles_deg: list[float] = Field(
        [75.0, -150.0, 75.0], min_length=1,
        description="Successive relative yaw moves (deg, + = left); their sum is where the scan ends.",
    )
    yaw_rate_rad_s: float = Field(0.6, gt=0, le=2.0, description="Largest yaw rate of the scan.")
    step_s: float = Field(0.1, gt=0, le=1.0, description="Setpoint duration (the scan is flown as steps of this).")
    dwell_s: float = Field(0.3, ge=0, le=5.0, description="Hover after each move (a few frames at each extreme).")
    body_radius_m: float = Field(0.07, gt=0, description="Refuse to yaw when the current clearance is below this.")
    max_attempts: int = Field(2, ge=1, description="Attempts per blocked spell: the scan, then (face_open) the turn.")
    face_open: bool = Field(True, description="After a scan, turn toward the most open observed heading.")
    look_ahead_m: float = Field(2.5, gt=0, le=10.0, description="How far along a heading its open stretch is measured.")
    min_gain_m: float = Field(0.5, gt=0, description="Turn only when the best heading is open this much farther than the current one.")
    on_codes: list[StopCode] = Field(
        [StopCode(c) for c in SCAN_CODES], min_length=1, description="Planner stop codes the scan answers."
    )

    @field_validator("angles_deg")
    @classmethod
    def _finite(cls, v):
        if not all(math.isfinite(a) and a != 0 for a in v):
            raise ValueError("every angle must be finite and non-zero")
        return v


class YawScanRecovery(Recovery[YawScanParams]):
    """Yaw in place: +75, -150, +75 degrees by default, at a bounded yaw rate."""

    Params = YawScanParams

    def attempt(self, request: RecoveryRequest) -> Optional[Plan]:
        p = self.params
        if request.attempt >= p.max_attempts or request.stop.code not in p.on_codes:
            return None
        state = request.state
        clearance = float(request.map.clearance(state.position_m[None])[0])
        if clearance < p.body_radius_m:
            return None
        if request.attempt == 0:
            return self._scan(state, clearance, request.setpoint_limits)
        return self._face_open(request, clearance) if p.face_open else None

    def _yaw(self, angle_rad: float, state, limits: SetpointLimits) -> list[Setpoint]:
        """n equal steps of step_s, the rate trimmed so that the move ends exactly at the angle;
        rate, step and dwell pieces within the vehicle's ``limits``."""
        p = self.params
        height_m = held_height(state, limits)
        rate = min(p.yaw_rate_rad_s, limits.max_yaw_rate_rad_s)
        step = min(p.step_s, limits.max_duration_s)
        n = max(1, math.ceil(abs(angle_rad) / (rate * step) - 1e-9))
        out = [Setpoint(0.0, 0.0, angle_rad / (n * step), height_m, step)] * n
        if p.dwell_s > 0:
            pieces = max(1, math.ceil(p.dwell_s / limits.max_duration_s - 1e-9))
            out += [Setpoint(0.0, 0.0, 0.0, height_m, p.dwell_s / pieces)] * pieces
        return out

    def _scan(self, state, clearance: float, limits: SetpointLimits) -> Plan:
        setpoints: list[Setpoint] = []
        for angle in self.params.angles_deg:
            setpoints += self._yaw(math.radians(angle), state, limits)
        return recovery_plan(state, setpoints, "yaw-scan", clearance_m=clearance,
                             end_yaw_change_rad=math.radians(sum(self.params.angles_deg)))

    def _scanned_range_rad(self) -> tuple[float, float]:
        heading = np.cumsum(np.radians(self.params.angles_deg))
        return min(0.0, float(heading.min())), max(0.0, float(heading.max()))

    def open_stretch_m(self, map, position_m: np.ndarray, headings_rad: np.ndarray, c: float) -> np.ndarray:
        """For each world heading, the distance from ``position_m`` along it over which the map is
        observed and keeps clearance ``c`` (sampled at half a cell, up to ``look_ahead_m``)."""
        step = 0.5 * float(map.voxel_size_m)
        r = np.arange(1, int(self.params.look_ahead_m / step) + 1) * step
        d = np.stack([np.cos(headings_rad), np.sin(headings_rad)], axis=1)
        pts = np.empty((len(headings_rad), len(r), 3))
        pts[..., :2] = position_m[:2] + d[:, None, :] * r[None, :, None]
        pts[..., 2] = position_m[2]
        flat = pts.reshape(-1, 3)
        ok = (np.asarray(map.clearance(flat)) >= c) & np.asarray(map.known(flat), dtype=bool)
        ok = ok.reshape(len(headings_rad), len(r))
        first_bad = np.where(ok.all(axis=1), len(r), np.argmin(ok, axis=1))
        return np.where(first_bad > 0, r[np.maximum(first_bad - 1, 0)], 0.0)

    def _face_open(self, request: RecoveryRequest, clearance: float) -> Optional[Plan]:
        p, state = self.params, request.state
        lo, hi = self._scanned_range_rad()
        offsets = np.radians(np.arange(math.degrees(lo), math.degrees(hi) + 1e-9, 5.0))
        headings = state.yaw_rad + offsets
        open_m = self.open_stretch_m(request.map, np.asarray(state.position_m), headings, request.min_clearance_m)
        here = float(self.open_stretch_m(request.map, np.asarray(state.position_m), np.array([state.yaw_rad]),
                                         request.min_clearance_m)[0])
        score = open_m.copy()
        if request.goal_world_m is not None:
            to_goal = np.asarray(request.goal_world_m)[:2] - np.asarray(state.position_m)[:2]
            bearing = math.atan2(to_goal[1], to_goal[0])
            score = score + 0.2 * np.cos(headings - bearing)  # ties: nearer the goal
        best = int(np.argmax(score))
        if open_m[best] < here + p.min_gain_m or abs(offsets[best]) < math.radians(5.0):
            return None
        return recovery_plan(state, self._yaw(float(offsets[best]), state, request.setpoint_limits), "yaw-scan",
                             clearance_m=clearance, turn_rad=float(offsets[best]), open_m=float(open_m[best]),
                             open_ahead_m=here)
