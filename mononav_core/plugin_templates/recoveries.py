"""The ``recoveries`` template of ``mononav new-plugin``: a checked sidestep recovery (placeholders: see the package)."""

__all__ = ["RECOVERY"]

RECOVERY = {
    "$package/__init__.py": '''\"\"\"$dist: the ``$name`` recovery (a checked sidestep toward the more open side).\"\"\"

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from mononav_core.interfaces import Params, Recovery
from mononav_core.types import Plan, Setpoint, StopCode

__all__ = ["${cls}Recovery"]


class ${cls}Params(Params):
    distance_m: float = Field(0.4, gt=0, le=2.0, description="How far to step sideways, per attempt.")
    min_distance_m: float = Field(0.1, gt=0, description="Refuse when less than this can be stepped safely.")
    speed_m_s: float = Field(0.2, gt=0, le=1.0, description="Sidestep speed (the vehicle's limit wins when lower).")
    max_attempts: int = Field(2, ge=1, le=10, description="Sidesteps per blocked spell.")
    on_codes: list[StopCode] = Field([StopCode.NO_VALID_PATH, StopCode.COLLISION_MONITOR, StopCode.START_OCCUPIED],
                                     min_length=1, description="Planner stop codes it answers.")


class ${cls}Recovery(Recovery):
    \"\"\"Step sideways (body-lateral translation at constant heading and height) toward the side
    whose end point has more clearance. The path is exactly what the setpoints fly (a straight
    segment), checked against the map at half-cell spacing: it keeps min(the planner's c, the
    clearance here) (the core's rule for every recovery) and stops before the first point that
    would not. Every setpoint lies within ``request.setpoint_limits``.\"\"\"

    Params = ${cls}Params

    def _safe_reach(self, map, here, direction, height, floor_m):
        """How far along ``direction`` the segment keeps ``floor_m``, sampled as the core
        checks it: n = ceil(length / half a cell) equal steps; shortened to the last good sample
        until every sample of the shorter segment is good."""
        spacing = 0.5 * float(map.voxel_size_m)
        reach = self.params.distance_m
        while reach >= self.params.min_distance_m:
            n = max(1, math.ceil(reach / spacing))
            t = reach * np.arange(1, n + 1) / n
            points = here + t[:, None] * direction
            points[:, 2] = height
            ok = np.asarray(map.clearance(points), dtype=np.float64) >= floor_m
            if ok.all():
                return reach
            first_bad = int(np.argmin(ok))
            reach = float(t[first_bad - 1]) if first_bad > 0 else 0.0
        return 0.0

    def attempt(self, request):
        p, state, lim = self.params, request.state, request.setpoint_limits
        if request.attempt >= p.max_attempts or request.stop.code not in p.on_codes:
            return None
        here = np.asarray(state.position_m, dtype=np.float64)
        height = float(min(max(state.height_m, lim.min_height_m), lim.max_height_m))
        left = state.T_world_body[:3, 1].copy()
        left[2] = 0.0
        left /= np.linalg.norm(left)
        ends = np.stack([here + p.distance_m * left, here - p.distance_m * left])
        ends[:, 2] = height
        side = 1.0 if request.map.clearance(ends[:1])[0] >= request.map.clearance(ends[1:])[0] else -1.0
        floor = min(request.min_clearance_m, float(request.map.clearance(here[None])[0]))
        reach = self._safe_reach(request.map, here, side * left, height, floor)
        if reach < p.min_distance_m:
            return None
        speed = min(p.speed_m_s, lim.max_speed_m_s)
        n = max(1, math.ceil(reach / (speed * lim.max_duration_s)))
        duration = reach / (speed * n)
        setpoints = (Setpoint(0.0, side * speed, 0.0, height, duration),) * n
        end = here + side * reach * left
        end[2] = height
        return Plan(setpoints, np.stack([here, end]), info={"recovery": "$name", "sidestep_m": side * reach})
''',
    "tests/test_contract.py": '''\"\"\"The core's recovery contract, run against ${cls}Recovery.\"\"\"

import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.recoveries import RecoveryContract
from $package import ${cls}Recovery


class Test${cls}Contract(RecoveryContract):
    @pytest.fixture
    def make_recovery(self):
        return lambda seed=0: ${cls}Recovery(${cls}Recovery.Params(), Context(seed=seed))
''',
}
