"""``rrtstar``'s ``stay_in_seen``: paths stay in observed space or in the vehicle's own space."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.config import validate_model
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan, Stop, VehicleState
from mononav_core.geometry import pose_2d
from mononav_planners.clearance_cache import ClearanceValidity
from mononav_planners.own_space import FlownPath, OwnSpace
from mononav_planners.path_follower import PolylinePath
from mononav_planners.rrtstar import RRTStarParams, RRTStarPlanner

FAST = dict(min_clearance_m=0.2, time_budget_s=5.0, max_state_checks=6000)
Z = 0.4


def make(seed=0, **params):
    return RRTStarPlanner(RRTStarParams(**{**FAST, **params}), Context(seed=seed))


class BoxesMap(PointSetMap):
    """A PointSetMap whose observed space is a union of axis-aligned boxes (unknown: free)."""

    def __init__(self, occupied, boxes):
        super().__init__(occupied)
        self.boxes = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in boxes]

    def known(self, points_world_m):
        p = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        for lo, hi in self.boxes:
            out |= np.all((p >= lo) & (p <= hi), axis=1)
        return out

    def distance_to_known(self, points):
        """Distance from each point to the nearest box (0 inside)."""
        d = np.full(len(points), np.inf)
        for lo, hi in self.boxes:
            d = np.minimum(d, np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1))
        return d


def dense(path, step=0.005):
    poly = PolylinePath(path)
    return np.array([poly.at(s) for s in np.arange(0.0, poly.length_m + step, step)])


def box(x0, x1, y0, y1):
    return ((x0, y0, 0.0), (x1, y1, 2.0))


# The camera saw a straight corridor ahead (|y| <= 0.6); on the left, unseen, a wall the map does
# not hold yet runs along y = 1.0. The goal lies ahead and to the left, beyond that wall.
CORRIDOR = box(-0.3, 4.0, -0.6, 0.6)
HIDDEN_WALL = wall_points((0.0, 1.0), (4.0, 1.0), spacing_m=0.02)
GOAL = np.array([3.0, 3.0, Z])


def test_old_rule_plans_through_unseen_space_into_the_hidden_wall():
    m = BoxesMap(np.zeros((0, 3)), [CORRIDOR])
    plan = make(1, stay_in_seen=False).plan(state_at(), GOAL, m)
    assert isinstance(plan, Plan) and not plan.info["goal_substituted"]
    path = dense(plan.candidates[0])
    hidden = PointSetMap(HIDDEN_WALL)  # the true world
    assert not m.known(path).all()
    assert hidden.clearance(path).min() < 0.05  # it crosses the wall it could not see


def test_new_rule_keeps_the_path_in_seen_space_and_heads_for_the_seen_point_nearest_the_goal():
    m = BoxesMap(np.zeros((0, 3)), [CORRIDOR])
    plan = make(1).plan(state_at(), GOAL, m)
    assert isinstance(plan, Plan)
    assert plan.info["stay_in_seen"] and plan.info["goal_unseen"] and plan.info["goal_substituted"]
    end = np.array(plan.info["goal_world_m"])
    assert m.known(end[None])[0]
    np.testing.assert_allclose(end[:2], [3.0, 0.6], atol=0.11)  # the corridor's corner nearest the goal
    path = dense(plan.candidates[0])
    # Every point is observed, up to half the motion-check spacing between two checked states.
    resolution = min(m.voxel_size_m, 0.2 / 2)
    assert m.distance_to_known(path).max() <= resolution / 2 + 1e-6
    assert PointSetMap(HIDDEN_WALL).clearance(path).min() >= 0.4 - resolution


def test_edges_obey_the_rule_an_unseen_gap_is_not_crossed():
    # Two seen rooms with an unseen gap between them; a seen bridge on the left joins them. The
    # straight edge start -> goal crosses the gap, so the path must take the bridge.
    rooms = [box(-0.3, 1.0, -0.6, 0.6), box(1.6, 3.0, -0.6, 0.6)]
    bridge = box(0.8, 1.8, 0.9, 1.4)
    connectors = [box(0.7, 1.0, 0.5, 1.4), box(1.6, 1.9, 0.5, 1.4)]
    goal = np.array([2.5, 0.0, Z])
    m = BoxesMap(np.zeros((0, 3)), rooms + [bridge] + connectors)
    resolution = 0.02
    plan = make(2, check_resolution_m=resolution, max_state_checks=8000).plan(state_at(), goal, m)
    assert isinstance(plan, Plan) and plan.info["exact_solution"] and not plan.info["goal_substituted"]
    path = dense(plan.candidates[0])
    assert m.distance_to_known(path).max() <= resolution / 2 + 1e-6
    assert path[:, 1].max() > 0.9  # over the bridge
    # Without the bridge the goal is valid but unreachable through seen space: a Stop that says so.
    closed = BoxesMap(np.zeros((0, 3)), rooms)
    stop = make(2, check_resolution_m=resolution, max_state_checks=1500).plan(state_at(), goal, closed)
    assert isinstance(stop, Stop) and "through seen space" in stop.reason
    # The old rule flies straight across the gap.
    old = make(2, stay_in_seen=False).plan(state_at(), goal, closed)
    assert isinstance(old, Plan) and not closed.known(dense(old.candidates[0])).all()


def test_the_validity_checker_agrees_with_a_direct_evaluation_of_the_rule():
    wall = wall_points((1.5, -0.5), (1.5, 0.5), spacing_m=0.05)
    m = BoxesMap(wall, [box(0.2, 3.0, -1.0, 1.0), box(-1.0, 0.0, 1.2, 2.0)])
    own = OwnSpace(np.array([[[0.0, 0.0], [-1.0, 0.0]]]), 0.25)
    c = 0.3
    v = ClearanceValidity(m, c, np.array([-2.0, -2.0]), 0.075, lambda q: np.column_stack([q, np.full(len(q), Z)]),
                          own_space=own)
    rng = np.random.default_rng(0)
    q = rng.uniform([-2.0, -2.0], [3.0, 2.0], size=(3000, 2))
    world = np.column_stack([q, np.full(len(q), Z)])
    expected = (m.clearance(world) >= c) & (m.known(world) | own.contains(q))
    got = np.array([v(list(p)) for p in q])
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(v.valid(q), expected)
    assert expected.sum() > 300 and (~expected).sum() > 300


def test_an_unseen_start_inside_the_body_radius_is_valid():
    m = BoxesMap(np.zeros((0, 3)), [box(0.2, 3.0, -0.6, 0.6)])  # the start (origin) is unseen
    goal = np.array([2.0, 0.0, Z])
    assert not m.known(np.array([[0.0, 0.0, Z]]))[0]
    plan = make(0).plan(state_at(), goal, m)  # body radius 0.25 m reaches the seen box
    assert isinstance(plan, Plan) and plan.info["exact_solution"]
    # With no body radius the start itself is still the vehicle's, but the 0.2 m to the seen box is not.
    stop = make(0, body_radius_m=0.0, max_state_checks=1500).plan(state_at(), goal, m)
    assert isinstance(stop, Stop) and "seen space" in stop.reason


def at(x, t, y=0.0, yaw=0.0):
    return VehicleState(float(t), pose_2d(x, y, Z, yaw))


def test_the_flown_path_counts_as_seen_and_a_new_run_forgets_it():
    m = BoxesMap(np.zeros((0, 3)), [box(0.1, 3.0, -0.6, 0.6)])  # the camera never looked back
    behind = np.array([-0.8, 0.0, Z])
    planner = make(3, max_state_checks=2000)
    planner.plan(at(-1.0, 0.0), np.array([2.0, 0.0, Z]), m)
    planner.plan(at(0.0, 1.0), np.array([2.0, 0.0, Z]), m)
    back = planner.plan(at(0.0, 2.0, yaw=np.pi), behind, m)
    assert isinstance(back, Plan) and not back.info["goal_substituted"] and back.info["exact_solution"]
    # A fresh planner (or time running backwards: a new run) has not flown there.
    for fresh in (make(3, max_state_checks=2000), planner):
        result = fresh.plan(at(0.0, 0.5, yaw=np.pi), behind, m)
        assert result.info["goal_unseen"] and result.info["goal_substituted"]
        if isinstance(result, Plan):  # it may only head into observed space
            assert m.known(np.array(result.info["goal_world_m"])[None])[0]


def test_everything_ahead_unseen_is_a_stop_that_says_so():
    m = BoxesMap(np.zeros((0, 3)), [box(20.0, 21.0, -0.5, 0.5)])  # nothing observed near the vehicle
    stop = make(0).plan(state_at(), np.array([3.0, 0.0, Z]), m)
    assert isinstance(stop, Stop) and "unseen" in stop.reason and stop.info["goal_unseen"]


def test_at_the_seen_frontier_closest_to_an_unseen_goal_it_stops_and_says_so():
    # The seen corridor ends where the vehicle is: the closest seen point to the goal is here.
    m = BoxesMap(np.zeros((0, 3)), [box(-3.0, 0.0, -0.6, 0.6)])
    stop = make(0).plan(state_at(), np.array([4.0, 0.0, Z]), m)
    assert isinstance(stop, Stop) and "unseen" in stop.reason


def test_flown_path_segments_and_limits():
    flown = FlownPath()
    for t, x in enumerate([0.0, 0.0, 1.0, 2.0]):
        flown.record(at(x, t))
    assert len(flown.positions()) == 3  # the repeated position adds nothing
    own = flown.own_space(np.array([2.0, 0.0]), 0.2, np.array([-1.0, -1.0]), np.array([3.0, 1.0]))
    assert own.contains(np.array([[0.5, 0.19], [1.5, -0.19], [2.1, 0.0]])).all()
    assert not own.contains(np.array([[0.5, 0.21], [-0.25, 0.0], [2.3, 0.0]])).any()
    assert own.contains_one([0.5, 0.19]) and not own.contains_one([0.5, 0.21])
    far = flown.own_space(np.array([10.0, 0.0]), 0.2, np.array([9.0, -1.0]), np.array([11.0, 1.0]))
    assert len(far.segments) == 1  # only the start: the flown segments are outside the box
    flown.record(at(5.0, 0.5))  # time ran backwards: a new run
    assert flown.positions().tolist() == [[5.0, 0.0, Z]]


def test_params_are_validated(tmp_path):
    p = RRTStarParams()
    assert p.stay_in_seen is True and p.body_radius_m == pytest.approx(0.25)
    for bad in ({"body_radius_m": -0.1}, {"body_radius_m": 5.0}, {"stay_in_seen": "maybe"}, {"stay_in_seen_m": True}):
        with pytest.raises(ConfigError):
            validate_model(RRTStarParams, bad, "planner", tmp_path)


class CellKnownMap(BoxesMap):
    """Observed space decided per cell of ``known_cell_m`` (as the voxel maps do); counts calls."""

    known_cell_m = 0.05

    def __init__(self, occupied, boxes):
        super().__init__(occupied, boxes)
        self.known_calls = 0

    def known(self, points_world_m):
        self.known_calls += 1
        p = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        centres = np.floor(p / self.known_cell_m + 0.5) * self.known_cell_m
        return super().known(centres)


@pytest.mark.parametrize("dims", [2, 3])
def test_per_cell_memo_of_known_is_exact_and_saves_queries(dims):
    m = CellKnownMap(wall_points((1.5, -0.5), (1.5, 0.5), spacing_m=0.05), [box(0.2, 3.0, -1.0, 1.0), box(-1.0, 0.03, 1.2, 2.0)])
    own = OwnSpace(np.zeros((1, 2, dims)), 0.25)
    lower = np.array([-2.0, -2.0, 0.0][:dims])
    to_world = (lambda q: np.column_stack([q, np.full(len(q), Z)])) if dims == 2 else (lambda q: np.asarray(q).reshape(-1, 3))
    v = ClearanceValidity(m, 0.3, lower, 0.075, to_world, own_space=own, plane_height_m=Z if dims == 2 else None)
    rng = np.random.default_rng(1)
    q = rng.uniform([-2.0, -2.0, 0.2][:dims], [3.0, 2.0, 1.0][:dims], size=(4000, dims))
    q = np.concatenate([q, q[:500] + 1e-4])  # near repeats: same cells
    world = to_world(q)
    expected = (m.clearance(world) >= 0.3) & (m.known(world) | own.contains(q))
    m.known_calls = 0
    got = np.array([v(list(p)) for p in q])
    np.testing.assert_array_equal(got, expected)
    assert v.known_queries == m.known_calls < 0.95 * np.count_nonzero(m.clearance(world) >= 0.3)
