"""What the route benchmarks share: the default planner's route with its planar obstacle cache
against the full scan it replaced, and equality of two routes or two plans (for ratios and
"0 routes differing" in one process). Imported by bench_planners.py, bench_route_growth.py and
bench_route_episode.py (run as ``python bench/NAME.py``, so this folder is on ``sys.path``)."""

from __future__ import annotations

import contextlib
import functools

import numpy as np

from mononav_core.types import Plan
from mononav_planners import horizon as horizon_module
from mononav_planners.route import plan_route

ROUTE_FIELDS = ("lower_xy_m", "free", "known", "reached", "value_m", "route_xy_m", "target_xy_m")


@contextlib.contextmanager
def full_scan_route():
    """``horizon`` with the route as before its planar obstacle cache."""
    original = horizon_module.plan_route
    horizon_module.plan_route = functools.partial(plan_route, full_scan=True)
    try:
        yield
    finally:
        horizon_module.plan_route = original


def same_route(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.kind == b.kind and all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ROUTE_FIELDS)


def same_plan(a, b) -> bool:
    if not (isinstance(a, Plan) and isinstance(b, Plan)):
        return type(a) is type(b) and getattr(a, "reason", None) == getattr(b, "reason", None)
    return a.setpoints == b.setpoints and np.array_equal(a.path_world_m, b.path_world_m)
