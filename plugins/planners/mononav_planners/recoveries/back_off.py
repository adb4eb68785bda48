"""``back-off``: retrace the flown path (known free) a short distance at slow speed.

How it flies: body translation at constant heading (yaw rate 0). Going back along the path is
then mostly body-backwards (vx < 0), with a lateral part where the path bent; the camera keeps
facing the blockage, so the map keeps seeing what stopped the planner, and the planner gets a
wider look at it from farther away. (Yaw-and-go would point the camera at space already flown;
it is not what this recovery does.)

The path is checked against the map like any plan: every point keeps a clearance of at least
min(c, clearance here) (never below ``body_radius_m``); the plan stops before the first point
that would not. Repeated attempts in one blocked spell continue from where the last one ended,
further back along the path (the retreat itself is part of the flown path and is skipped).
"""

from __future__ import annotations

from typing import Optional

import numpy as np
from pydantic import Field

from mononav_core.interfaces import Params, Recovery, RecoveryRequest
from mononav_core.types import Plan, StopCode

from .motion import (first_violation, held_height, recovery_plan, setpoint_path, translation_setpoints,
                     within_limits)

BACK_OFF_CODES = ("no_valid_path", "goal_unseen", "no_progress", "start_occupied", "unknown", "collision_monitor")


class BackOffParams(Params):
    """``recoveries: [{type: back-off, ...}]``."""

    distance_m: float = Field(0.6, gt=0, le=5.0, description="How far back along the flown path, per attempt.")
    min_distance_m: float = Field(0.15, gt=0, description="Refuse when less than this can be retraced safely.")
    speed_m_s: float = Field(0.2, gt=0, le=1.0, description="Retreat speed (slow: the camera looks the other way).")
    step_s: float = Field(0.1, gt=0, le=1.0, description="Longest setpoint duration.")
    path_resolution_m: float = Field(
        0.2, gt=0, le=1.0, description="Flown points closer than this to the previous waypoint are skipped (estimate jitter)."
    )
    body_radius_m: float = Field(0.07, gt=0, description="The clearance of the retreat never goes below this.")
    max_attempts: int = Field(2, ge=1, description="Retreats per blocked spell.")
    on_codes: list[StopCode] = Field(
        [StopCode(c) for c in BACK_OFF_CODES], min_length=1, description="Planner stop codes it answers."
    )


def _retrace(start_m: np.ndarray, flown_m: np.ndarray, from_index: int, distance_m: float,
             resolution_m: float) -> tuple[np.ndarray, list[int]]:
    """Waypoints from ``start_m`` back along ``flown_m[from_index::-1]`` over ``distance_m``, and
    the flown index each waypoint after the start came from. Flown points closer than
    ``resolution_m`` to the last waypoint are skipped: the estimate jitters while the vehicle
    hovers or yaws in place, and retracing that jitter would spend the distance going nowhere."""
    points, owners = [start_m], []
    left = distance_m
    last = start_m
    for i in range(from_index, -1, -1):
        q = flown_m[i]
        step = float(np.linalg.norm(q[:2] - last[:2]))
        if step < resolution_m and i > 0:
            continue
        if step < 1e-6:
            continue
        if step >= left:
            points.append(last + (q - last) * (left / step))
            owners.append(i)
            return np.array(points), owners
        points.append(q)
        owners.append(i)
        left -= step
        last = q
    return np.array(points), owners


class BackOffRecovery(Recovery[BackOffParams]):
    """Fly back along the flown path, body-backwards at constant heading, checked."""

    Params = BackOffParams

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        self._resume_index: Optional[int] = None  # flown index the last retreat of this spell reached

    def attempt(self, request: RecoveryRequest) -> Optional[Plan]:
        p = self.params
        if request.attempt == 0:
            self._resume_index = None
        if request.attempt >= p.max_attempts or request.stop.code not in p.on_codes:
            return None
        state = request.state
        flown = np.asarray(request.flown_path_world_m, dtype=np.float64).reshape(-1, 3)
        if len(flown) < 2:
            return None
        here = np.array(state.position_m, dtype=np.float64)
        clearance_here = float(request.map.clearance(here[None])[0])
        need = max(p.body_radius_m, min(request.min_clearance_m, clearance_here))
        if clearance_here < p.body_radius_m:
            return None
        start_index = len(flown) - 1 if self._resume_index is None else min(self._resume_index, len(flown) - 1)
        waypoints, owners = _retrace(here, flown, start_index, p.distance_m, p.path_resolution_m)
        limits = request.setpoint_limits
        waypoints[:, 2] = held_height(state, limits)  # the height is held; the flown path's is the estimate's
        if len(waypoints) < 2:
            return None
        setpoints = translation_setpoints(state, waypoints, *within_limits(limits, p.speed_m_s, p.step_s))
        path = setpoint_path(state, setpoints)
        bad = first_violation(request.map, path, need)
        if bad is not None:
            setpoints = setpoints[: max(bad - 1, 0)]
            path = path[: max(bad - 1, 0) + 1]
        if not setpoints or float(np.linalg.norm(path[-1, :2] - here[:2])) < p.min_distance_m - 1e-9:
            return None
        # Resume from the flown point nearest to where this retreat ends.
        ends = np.array([flown[i] for i in owners])
        self._resume_index = owners[int(np.argmin(np.linalg.norm(ends[:, :2] - path[-1, :2], axis=1)))]
        return recovery_plan(state, setpoints, "back-off", retreat_m=float(np.linalg.norm(path[-1, :2] - here[:2])),
                             required_clearance_m=need)
