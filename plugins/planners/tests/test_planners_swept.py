"""Exact swept-volume check (python-fcl capsules against occupied cells) vs the sampled check."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan
from mononav_planners.path_follower import PolylinePath
from mononav_planners.primitives import MotionPrimitivePlanner, PrimitivesParams
from mononav_planners.rrtstar import RRTStarParams, RRTStarPlanner
from mononav_planners.swept_volume import SweptVolumeCheck, swept_collisions


def pole(x, y, z_range=(0.0, 1.0)):
    """A thin vertical obstacle: one column of cells."""
    return wall_points((x, y), (x, y), z_range=z_range)


@pytest.mark.parametrize("gap, hit", [(0.19, True), (0.21, False)])
def test_capsule_against_a_cell_at_a_known_distance(gap, hit):
    voxel = 0.05
    cell = np.array([[1.0, gap + voxel / 2, 0.4]])  # box face at y = gap from the segment
    segment = np.array([[0.0, 0.0, 0.4], [2.0, 0.0, 0.4]])
    check = SweptVolumeCheck(cell, voxel, 0.2, segment[None])
    assert check.polyline_collides(segment) is hit
    single_point = SweptVolumeCheck(cell, voxel, 0.2, np.array([[[1.0, 0.0, 0.4]]]))
    assert single_point.polyline_collides(np.array([[1.0, 0.0, 0.4]])) is hit


def test_only_cells_near_the_path_become_boxes():
    far = np.random.default_rng(0).uniform(20, 30, size=(5000, 3))
    near = pole(1.0, 0.1)
    check = SweptVolumeCheck(np.concatenate([far, near]), 0.05, 0.2, np.array([[[0.0, 0.0, 0.4], [2.0, 0.0, 0.4]]]))
    assert 0 < check.cell_count <= len(near)


def test_exact_check_catches_a_thin_obstacle_between_samples():
    # Extension samples every 0.5 m; a pole between two of them on the straight path.
    params = dict(preset="paper-comparison", extension_samples=2)
    sampled = MotionPrimitivePlanner(PrimitivesParams(**params, collision_check="sampled"), Context())
    exact = MotionPrimitivePlanner(PrimitivesParams(**params, collision_check="exact"), Context())
    m = PointSetMap(pole(1.25, 0.05))
    goal = np.array([10.0, 0.0, 0.4])
    straight = sampled.library.straight_index
    a = sampled.plan(state_at(), goal, m)
    b = exact.plan(state_at(), goal, m)
    # The sampled check sees every checked point >= 0.25 m from the pole: the straight one passes.
    assert m.clearance(a.candidates[straight]).min() > 0.2
    assert a.chosen_index == straight
    # The swept capsule of the straight primitive passes 0.05 m from the pole: ruled out.
    assert not b.feasible[straight] and b.chosen_index != straight
    assert swept_collisions(m, a.candidates[straight], 0.2)[0]


def test_exact_and_sampled_agree_on_clear_cases():
    rng = np.random.default_rng(1)
    c = 0.2
    sampled = MotionPrimitivePlanner(PrimitivesParams(preset="paper-comparison"), Context())
    exact = MotionPrimitivePlanner(PrimitivesParams(preset="paper-comparison", collision_check="exact"), Context())
    compared = 0
    for _ in range(12):
        poles = rng.uniform([0.3, -1.5], [2.5, 1.5], size=(4, 2))
        m = PointSetMap(np.concatenate([pole(x, y) for x, y in poles]))
        goal = np.array([10.0, rng.uniform(-3, 3), 0.4])
        a, b = sampled.plan(state_at(), goal, m), exact.plan(state_at(), goal, m)
        cands = (a if isinstance(a, Plan) else a).candidates
        point_clearance = m.clearance(cands.reshape(-1, 3)).reshape(cands.shape[:2]).min(axis=1)
        # Clear cases: sampled clearance well away from c (beyond sample spacing + cell size).
        clear = np.abs(point_clearance - c) > 0.1
        np.testing.assert_array_equal(a.feasible[clear], b.feasible[clear])
        compared += int(clear.sum())
        if np.all(clear):
            assert getattr(a, "chosen_index", None) == getattr(b, "chosen_index", None)
    assert compared > 60


def test_rrtstar_exact_mode_keeps_clearance_along_every_segment():
    # Coarse motion checks (0.6 m) would let a path slip between thin poles; the exact check does not.
    poles = [(1.0, y) for y in np.arange(-2.0, 2.01, 0.45)] + [(2.0, y) for y in np.arange(-1.8, 2.01, 0.45)]
    m = PointSetMap(np.concatenate([pole(x, y) for x, y in poles]))
    params = dict(min_clearance_m=0.15, time_budget_s=2.0, max_state_checks=6000, check_resolution_m=0.6, collision_check="exact")
    goal = np.array([3.5, 0.0, 0.4])

    def dense_clearance(plan):
        poly = PolylinePath(plan.candidates[0])
        return m.clearance(np.array([poly.at(s) for s in np.arange(0, poly.length_m, 0.005)])).min()

    exact = RRTStarPlanner(RRTStarParams(**params), Context(seed=2)).plan(state_at(), goal, m)
    assert isinstance(exact, Plan), exact
    assert dense_clearance(exact) >= 0.15 - 1e-9
    # The same query with the sampled check only: the coarse checks miss the poles.
    sampled = RRTStarPlanner(RRTStarParams(**{**params, "collision_check": "sampled"}), Context(seed=2)).plan(state_at(), goal, m)
    assert isinstance(sampled, Plan) and dense_clearance(sampled) < 0.15
