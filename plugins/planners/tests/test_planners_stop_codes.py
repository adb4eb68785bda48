"""Machine-readable stop codes of primitives and rrtstar, and RRT*'s deterministic budget."""

from __future__ import annotations

import numpy as np

from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan, Stop, StopCode
from mononav_planners.rrtstar import RRTStarParams, RRTStarPlanner

GOAL = np.array([4.0, 0.0, 0.4])


def rrt(**kwargs) -> RRTStarPlanner:
    return RRTStarPlanner(RRTStarParams(stay_in_seen=False, **kwargs), Context(seed=3))


def ring(center, radius, n=120):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = [wall_points(center + radius * np.array([np.cos(u), np.sin(u)]),
                       center + radius * np.array([np.cos(v), np.sin(v)]), spacing_m=0.05)
           for u, v in zip(a, np.roll(a, -1))]
    return np.concatenate(pts)


def test_rrtstar_start_inside_the_margin_is_start_occupied():
    m = PointSetMap(wall_points((0.3, -3.0), (0.3, 3.0)))
    stop = rrt().plan(state_at(), GOAL, m)
    assert isinstance(stop, Stop) and stop.code is StopCode.START_OCCUPIED
    assert "start is within" in stop.reason


def test_rrtstar_unreachable_goal_is_no_valid_path_on_the_check_budget():
    # The goal is valid but sealed in a ring: the search spends its state checks and stops.
    m = PointSetMap(ring(GOAL[:2], 1.2))
    stop = rrt(max_state_checks=3000).plan(state_at(), GOAL, m)
    assert isinstance(stop, Stop) and stop.code is StopCode.NO_VALID_PATH
    assert stop.info["stopped_by"] == "state_checks" and stop.info["time_cap_fired"] is False


def test_rrtstar_time_cap_is_reported_when_it_fires():
    m = PointSetMap(ring(GOAL[:2], 1.2))
    stop = rrt(max_state_checks=None, time_budget_s=0.05).plan(state_at(), GOAL, m)
    assert isinstance(stop, Stop) and stop.code is StopCode.TIMEOUT
    assert stop.info["time_cap_fired"] is True and "time cap" in stop.reason


def test_rrtstar_default_budget_is_deterministic():
    m = PointSetMap(wall_points((2.0, -0.6), (2.0, 3.0)))
    a, b = rrt().plan(state_at(), GOAL, m), rrt().plan(state_at(), GOAL, m)
    assert isinstance(a, Plan) and isinstance(b, Plan)
    assert a.info["stopped_by"] != "time" and a.info["time_cap_fired"] is False
    assert a.setpoints == b.setpoints and a.info["state_checks"] == b.info["state_checks"]
    assert RRTStarParams().max_state_checks is not None and RRTStarParams().time_budget_s >= 5.0
