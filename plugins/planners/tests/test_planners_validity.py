"""The lazy clearance grid decides exactly what a direct map query decides, with far fewer calls."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import state_at
from mononav_planners.clearance_cache import ClearanceValidity
from mononav_planners.primitives import MotionPrimitivePlanner, PrimitivesParams


class CountingMap(PointSetMap):
    """A PointSetMap that counts its query calls."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.clearance_calls = 0
        self.known_calls = 0

    def clearance(self, points_world_m):
        self.clearance_calls += 1
        return super().clearance(points_world_m)

    def known(self, points_world_m):
        self.known_calls += 1
        return super().known(points_world_m)


def scene(policy: str) -> CountingMap:
    rng = np.random.default_rng(0)
    walls = [wall_points(rng.uniform(-1, 4, 2), rng.uniform(-1, 4, 2), spacing_m=0.05) for _ in range(6)]
    box = (np.array([-1.0, -1.0, 0.0]), np.array([2.5, 4.0, 2.0]))
    return CountingMap(np.concatenate(walls), unknown_policy=policy, known_box=box)


@pytest.mark.parametrize("policy", ["free", "occupied"])
@pytest.mark.parametrize("dims", [2, 3])
def test_grid_decisions_equal_direct_queries(policy, dims):
    m = scene(policy)
    c = 0.3
    lower = np.array([-1.5, -1.5, 0.1][:dims])

    def to_world(q):
        q = np.asarray(q, dtype=np.float64).reshape(-1, dims)
        return q if dims == 3 else np.column_stack([q, np.full(len(q), 0.4)])

    validity = ClearanceValidity(m, c, lower, c / 4, to_world)
    states = np.random.default_rng(1).uniform(lower, [4.5, 4.5, 1.5][:dims], size=(2000, dims))
    calls_before, known_before = m.clearance_calls, m.known_calls
    grid = np.array([validity(list(q)) for q in states])
    calls = m.clearance_calls - calls_before
    known_calls = m.known_calls - known_before
    direct = m.clearance(to_world(states)) >= c
    np.testing.assert_array_equal(grid, direct)
    assert 0 < grid.sum() < len(grid)  # both verdicts occur
    assert calls < len(states) / 4, calls  # batched blocks + the undecided band only
    if policy == "free":
        assert known_calls == 0


def test_primitives_make_one_batched_clearance_call_per_replan():
    m = CountingMap(wall_points((1.6, -3.0), (1.6, 0.05)))
    planner = MotionPrimitivePlanner(PrimitivesParams(preset="paper-comparison"))
    planner.plan(state_at(), np.array([10.0, 0.0, 0.4]), m)
    assert m.clearance_calls == 1 and m.known_calls == 0
