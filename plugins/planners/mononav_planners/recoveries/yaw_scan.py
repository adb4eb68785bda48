"""``yaw-scan``: yaw in place to look at the sides, then back (Nav2's Spin, for mapping).

The camera sees about 62 degrees, so a blocked fan says nothing about an opening beside the
view. Turning +75 degrees, then -150, then +75 brings both sides into view and ends at the
original heading; the planner is then asked again with the sides mapped. A hovering body does
not move while it yaws, so the scan is safe wherever the vehicle is not already in collision:
it is refused when the current clearance is below the body radius.
"""

from __future__ import annotations

import math
from typing import Optional

from pydantic import Field, field_validator

from mononav_core.interfaces import Params, Recovery, RecoveryRequest
from mononav_core.types import Plan, Setpoint, StopCode

from .motion import recovery_plan

# Stops a look at the sides can help with (not the loop's own endings).
SCAN_CODES = ("no_valid_path", "goal_unseen", "no_progress", "goal_occupied", "unknown")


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
    max_attempts: int = Field(1, ge=1, description="Scans per blocked spell (the map already learned the sides).")
    on_codes: list[StopCode] = Field(
        [StopCode(c) for c in SCAN_CODES], min_length=1, description="Planner stop codes the scan answers."
    )

    @field_validator("angles_deg")
    @classmethod
    def _finite(cls, v):
        if not all(math.isfinite(a) and a != 0 for a in v):
            raise ValueError("every angle must be finite and non-zero")
        return v


class YawScanRecovery(Recovery):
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
        height = state.height_m
        setpoints: list[Setpoint] = []
        for angle in p.angles_deg:
            a = math.radians(angle)
            n = max(1, math.ceil(abs(a) / (p.yaw_rate_rad_s * p.step_s) - 1e-9))
            # n equal steps of step_s, the rate trimmed so the move ends exactly at the angle.
            setpoints += [Setpoint(0.0, 0.0, a / (n * p.step_s), height, p.step_s)] * n
            if p.dwell_s > 0:
                setpoints.append(Setpoint(0.0, 0.0, 0.0, height, p.dwell_s))
        return recovery_plan(state, setpoints, "yaw-scan", clearance_m=clearance,
                             end_yaw_change_rad=math.radians(sum(p.angles_deg)))
