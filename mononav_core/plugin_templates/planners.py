"""The ``planners`` template of ``mononav new-plugin``: a fan of constant-yaw-rate arcs (placeholders: see the package)."""

__all__ = ["PLANNER"]

PLANNER = {
    "$package/__init__.py": '''"""$dist: the ``$name`` planner (a fan of constant-yaw-rate arcs)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from mononav_core.interfaces import Params, Planner
from mononav_core.types import Plan, Setpoint, Stop, StopCode

__all__ = ["${cls}Planner"]


class ${cls}Params(Params):
    speed_m_s: float = Field(1.0, gt=0, le=3.0, description="Forward speed along every arc.")
    duration_s: float = Field(1.5, gt=0, le=5.0, description="How long one arc is flown (its length is speed x duration).")
    max_yaw_rate_rad_s: float = Field(0.8, gt=0, le=3.0, description="Sharpest turn of the fan.")
    arcs: int = Field(7, ge=3, le=41, description="Arcs in the fan (odd keeps one straight ahead).")
    samples: int = Field(16, ge=2, le=200, description="Checked points per arc.")
    min_clearance_m: float = Field(0.3, ge=0, description="Every checked point keeps at least this from obstacles.")


class ${cls}Planner(Planner):
    """Among the arcs whose every point keeps ``min_clearance_m``, fly the one that comes nearest
    the goal (no goal: the one with the most clearance); ties go to the gentlest turn. Each arc is
    ONE constant setpoint, so the checked points lie exactly on the flown path."""

    Params = ${cls}Params

    @property
    def required_clearance_m(self) -> float:
        return self.params.min_clearance_m

    def _arc(self, state, yaw_rate):
        p = self.params
        t = np.linspace(0.0, p.duration_s, p.samples)
        v, w = p.speed_m_s, yaw_rate
        if abs(w) < 1e-9:
            x, y = v * t, np.zeros_like(t)
        else:
            x, y = v / w * np.sin(w * t), v / w * (1.0 - np.cos(w * t))
        body = np.stack([x, y, np.zeros_like(t)], axis=1)
        path = body @ state.T_world_body[:3, :3].T + state.position_m  # body -> world
        path[0] = state.position_m  # exactly the start (no rounding)
        return Plan((Setpoint(v, 0.0, float(w), state.height_m, p.duration_s),), path)

    def straight_plan(self, state):
        return self._arc(state, 0.0)

    def plan(self, state, goal_world_m, map, deadline=None):
        if goal_world_m is not None:
            goal_world_m = np.asarray(goal_world_m, dtype=np.float64)
            if goal_world_m.shape != (3,) or not np.all(np.isfinite(goal_world_m)):
                raise ValueError(f"goal must be 3 finite numbers (x, y, z in m), got {goal_world_m.tolist()}")
        p = self.params
        rates = np.linspace(-p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s, p.arcs)
        plans = [self._arc(state, w) for w in rates]
        paths = np.stack([pl.path_world_m for pl in plans])
        clearance = map.clearance(paths.reshape(-1, 3)).reshape(len(plans), -1).min(axis=1)
        feasible = clearance >= p.min_clearance_m
        if not feasible.any():
            return Stop(f"no arc keeps {p.min_clearance_m} m of clearance (best {clearance.max():.2f} m)",
                        code=StopCode.NO_VALID_PATH)
        if goal_world_m is None:
            score = -clearance
        else:
            score = np.linalg.norm(paths - goal_world_m, axis=2).min(axis=1)
        best = score[feasible].min()
        tied = np.flatnonzero(feasible & (score <= best + 1e-9))
        k = int(tied[np.argmin(np.abs(rates[tied]))])
        chosen = plans[k]
        return Plan(chosen.setpoints, chosen.path_world_m, candidates=paths, feasible=feasible, chosen_index=k,
                    info={"yaw_rate_rad_s": float(rates[k]), "min_clearance_m": float(clearance[k])})
''',
    "tests/test_contract.py": '''"""The core's planner contract, run against ${cls}Planner."""

import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.planners import PlannerContract
from $package import ${cls}Planner


class Test${cls}Contract(PlannerContract):
    clearance_tolerance_m = 0.0  # the checked points are the flown path

    @pytest.fixture
    def make_planner(self):
        return lambda seed=0: ${cls}Planner(${cls}Planner.Params(), Context(seed=seed))
''',
}
