"""``escape-margin``: leave a start that lies inside the clearance margin (``start_occupied``).

A planner refuses to start within c of an occupied cell, although nothing is hit yet; the way
out is toward increasing clearance. The direction is found by finite differences of the map's
clearance: at each step of ``step_m`` the 16 directions of the horizontal circle of that radius
are probed in one batched query and the best one taken (a discrete steepest ascent, which also
works where the field is flat or symmetric, where a central-difference gradient vanishes).
Steps stop once the clearance reaches c plus ``margin_m``, at a local maximum, or after
``max_distance_m``. The flown path is checked against the map: its clearance never falls below
the start's (it only moves away), nor below ``body_radius_m``. The height is held and the
heading kept (body translation, yaw rate 0).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from pydantic import Field

from mononav_core.interfaces import Params, Recovery, RecoveryRequest
from mononav_core.types import Plan, StopCode

from .motion import (first_violation, held_height, recovery_plan, setpoint_path, translation_setpoints,
                     within_limits)


class EscapeMarginParams(Params):
    """``recoveries: [{type: escape-margin, ...}]``."""

    step_m: float = Field(0.05, gt=0, le=0.5, description="Length of one ascent step (and the probe radius).")
    directions: int = Field(16, ge=4, le=360, description="Directions probed per step.")
    margin_m: float = Field(0.05, ge=0, description="Stop once the clearance reaches c + this.")
    max_distance_m: float = Field(0.6, gt=0, le=3.0, description="Longest escape per attempt.")
    speed_m_s: float = Field(0.2, gt=0, le=1.0, description="Escape speed.")
    step_s: float = Field(0.1, gt=0, le=1.0, description="Longest setpoint duration.")
    body_radius_m: float = Field(0.07, gt=0, description="The escape never comes closer than this to an obstacle.")
    max_attempts: int = Field(3, ge=1, description="Escapes per blocked spell.")


class EscapeMarginRecovery(Recovery[EscapeMarginParams]):
    """Move along increasing clearance until the start is outside the margin (``start_occupied`` only)."""

    Params = EscapeMarginParams

    def _ascent(self, map, start_m: np.ndarray, target_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Waypoints of the steepest ascent from ``start_m`` and their clearances."""
        p = self.params
        theta = 2.0 * math.pi * np.arange(p.directions) / p.directions
        ring = p.step_m * np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
        points = [start_m]
        values = [float(map.clearance(start_m[None])[0])]
        for _ in range(int(math.ceil(p.max_distance_m / p.step_m - 1e-9))):
            if values[-1] >= target_m:
                break
            probes = points[-1] + ring
            c = np.asarray(map.clearance(probes), dtype=np.float64)
            best = int(np.argmax(c))
            if c[best] <= values[-1] + 1e-9:
                break  # a local maximum of the clearance
            points.append(probes[best])
            values.append(float(c[best]))
        return np.array(points), np.array(values)

    def attempt(self, request: RecoveryRequest) -> Optional[Plan]:
        p = self.params
        if request.attempt >= p.max_attempts or request.stop.code != StopCode.START_OCCUPIED:
            return None
        state = request.state
        here = np.array(state.position_m, dtype=np.float64)
        target = request.min_clearance_m + p.margin_m
        waypoints, values = self._ascent(request.map, here, target)
        if len(waypoints) < 2 or values[0] < p.body_radius_m:
            return None
        limits = request.setpoint_limits
        waypoints[:, 2] = held_height(state, limits)
        setpoints = translation_setpoints(state, waypoints, *within_limits(limits, p.speed_m_s, p.step_s))
        path = setpoint_path(state, setpoints)
        bad = first_violation(request.map, path, max(p.body_radius_m, values[0]))
        if bad is not None:
            setpoints, path = setpoints[: max(bad - 1, 0)], path[: max(bad - 1, 0) + 1]
        if not setpoints:
            return None
        end_clearance = float(request.map.clearance(path[-1:])[0])
        return recovery_plan(state, setpoints, "escape-margin", start_clearance_m=float(values[0]),
                             end_clearance_m=end_clearance, reached=bool(end_clearance >= request.min_clearance_m))
