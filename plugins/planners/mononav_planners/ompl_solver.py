"""One geometric planning query with the PyPI ``ompl`` 2.x (nanobind) bindings.

These bindings have no ScopedState: states come from ``space.allocState()`` and are indexed
like lists, and a plain Python callable is the state validity checker. Motions are checked by
OMPL's discrete motion validator at ``resolution_m`` (a Python motion validator is not honoured
by every planner, e.g. KPIECE calls an overload a Python override cannot replace).

Determinism: OMPL's RNG seeds every new RNG instance from one process-wide generator;
``RNG.setSeed`` re-seeds that generator, so a planner and sampler created right after it draw a
reproducible sequence. Time budgets are wall-clock, so a run is reproducible only when the
planner stops on the state-check budget (or a first solution) before the time budget; see
``THREADED_PLANNERS`` for the planners that cannot take the state-check budget.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

# Geometric planners of ompl 2.0.1's Python bindings (``dir(ompl.geometric)``), selectable by name.
OMPL_PLANNERS = (
    "AORRTC",
    "BFMT",
    "BITstar",
    "BKPIECE1",
    "FMT",
    "InformedRRTstar",
    "KPIECE1",
    "LBKPIECE1",
    "PRM",
    "PRMstar",
    "RRT",
    "RRTConnect",
    "RRTstar",
    "SORRTstar",
)

# Planners that evaluate the termination condition from a second thread (PRM's roadmap and
# solution threads). A Python termination condition would need the GIL there while the main
# thread holds it (deadlock), so these stop on the time budget only and are not reproducible.
THREADED_PLANNERS = frozenset({"PRM", "PRMstar"})


@dataclass(frozen=True)
class SolveResult:
    """``points`` (N, dims) of the solution path (empty when none), ``exact`` when it reaches the
    goal region, OMPL's ``status`` string, the number of state ``checks``, ``time_s``, and what
    ended the search: ``stopped_by`` 'state_checks' or 'planner' (reproducible for a seed) or
    'time' (the wall-clock budget: not reproducible)."""

    points: np.ndarray
    exact: bool
    status: str
    checks: int
    time_s: float
    stopped_by: str = "planner"


def solve(
    planner_name: str,
    lower: np.ndarray,
    upper: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    is_valid: Callable[[list], bool],
    resolution_m: float,
    time_budget_s: float,
    max_state_checks: Optional[int],
    seed: int,
    goal_tolerance_m: float,
    simplify: bool,
) -> SolveResult:
    """Plan from ``start`` to ``goal`` (both of length dims) inside the box [lower, upper]."""
    import time

    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    dims = len(start)
    previous_level = ou.getLogLevel()
    try:
        ou.setLogLevel(ou.LOG_NONE)  # setSeed complains (harmlessly) once sampling has started
        ou.RNG.setSeed(int(seed))
        ou.setLogLevel(ou.LOG_ERROR)  # no per-query info lines
        space = ob.RealVectorStateSpace(dims)
        bounds = ob.RealVectorBounds(dims)
        for i in range(dims):
            bounds.setLow(i, float(lower[i]))
            bounds.setHigh(i, float(upper[i]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)
        checks = [0]

        def validity(state) -> bool:
            checks[0] += 1
            return bool(is_valid([state[i] for i in range(dims)]))

        setup.setStateValidityChecker(validity)
        info = setup.getSpaceInformation()
        extent = float(np.linalg.norm(np.asarray(upper) - np.asarray(lower)))
        info.setStateValidityCheckingResolution(min(1.0, max(resolution_m / extent, 1e-6)))
        setup.setPlanner(getattr(og, planner_name)(info))
        start_state, goal_state = space.allocState(), space.allocState()
        for i in range(dims):
            start_state[i] = float(start[i])
            goal_state[i] = float(goal[i])
        setup.setStartAndGoalStates(start_state, goal_state, float(goal_tolerance_m))
        stop = ob.timedPlannerTerminationCondition(float(time_budget_s))
        if max_state_checks is not None and planner_name not in THREADED_PLANNERS:
            budget = ob.PlannerTerminationCondition(lambda: checks[0] >= max_state_checks)
            stop = ob.plannerOrTerminationCondition(stop, budget)
        t0 = time.perf_counter()
        status = setup.solve(stop)
        search_s = time.perf_counter() - t0
        label = status.asString()
        if max_state_checks is not None and planner_name not in THREADED_PLANNERS and checks[0] >= max_state_checks:
            stopped_by = "state_checks"
        elif search_s >= time_budget_s:
            stopped_by = "time"
        else:
            stopped_by = "planner"
        found = setup.haveSolutionPath()
        exact = bool(setup.haveExactSolutionPath())
        if found and simplify:
            setup.simplifySolution()
        elapsed = time.perf_counter() - t0
        if not found:
            return SolveResult(np.zeros((0, dims)), False, label, checks[0], elapsed, stopped_by)
        path = setup.getSolutionPath()
        points = np.array([[path.getState(k)[i] for i in range(dims)] for k in range(path.getStateCount())])
        return SolveResult(points, exact, label, checks[0], elapsed, stopped_by)
    finally:
        ou.setLogLevel(previous_level)
