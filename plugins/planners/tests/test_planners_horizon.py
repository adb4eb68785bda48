"""The receding-horizon sequence search (``horizon``): contract, checked == flown, stop codes."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import PlannerContract, empty_map, fly_setpoints, state_at
from mononav_core.geometry import pose_2d
from mononav_core.types import Plan, Stop, StopCode, VehicleState
from mononav_planners.horizon import HorizonPlanner, HorizonParams


def make(**kwargs) -> HorizonPlanner:
    return HorizonPlanner(HorizonParams(**kwargs), Context(seed=0))


class TestHorizonContract(PlannerContract):
    # Slow segments and yaw in place fit in the contract's 0.9 m room (the search rightly flies
    # them; the stall rule stops it later), so the enclosure here is tighter than c: a start
    # inside the margin, which must be a Stop.
    enclosure_half_size_m = 0.28

    @pytest.fixture
    def make_planner(self):
        return lambda seed=0: HorizonPlanner(HorizonParams(min_clearance_m=0.3), Context(seed=seed))


def fly_from(state, setpoints):
    """World x, y at every setpoint boundary of ``setpoints`` flown (ideal tracking) from ``state``."""
    xy_body, yaw = fly_setpoints(setpoints, 0.0)
    c, s = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
    return xy_body @ np.array([[c, s], [-s, c]]) + state.position_m[:2], yaw


def test_blocked_straight_with_an_opening_to_the_side_is_taken():
    # A wall across the way 1.3 m ahead, open only on the left beyond y = 0.7.
    planner = make(min_clearance_m=0.5)
    m = PointSetMap(wall_points((1.3, -4.0), (1.3, 0.7)))
    state = state_at()
    plan = planner.plan(state, np.array([10.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan)
    flown, yaw = fly_from(state, plan.setpoints)
    assert yaw > 0.2, f"expected a turn toward the opening on the left, yaw {yaw:.2f} rad"
    # The whole checked sequence keeps c (not only the flown segment).
    assert m.clearance(plan.path_world_m).min() >= 0.5
    # Two more replans from where the plan ends get past the wall's end.
    for _ in range(4):
        state = state_at(*flown[-1], 0.4, yaw)
        plan = planner.plan(state, np.array([10.0, 0.0, 0.4]), m)
        assert isinstance(plan, Plan)
        flown, dyaw = fly_from(state, plan.setpoints)
        yaw = state.yaw_rad + dyaw
    assert flown[-1][1] > 0.7 + 0.5 - 1e-6 or flown[-1][0] > 1.3, f"did not get round the wall: {flown[-1]}"


@pytest.mark.parametrize("scene", ["open", "wall-left-open", "wall-right-open", "corridor"])
def test_checked_sequence_is_the_flown_sequence(scene):
    """Integrating the emitted setpoints (and the rest of the chosen sequence's setpoints) from the
    state reproduces every checked point: what is checked is what is flown."""
    walls = {
        "open": np.zeros((0, 3)),
        "wall-left-open": wall_points((1.6, -4.0), (1.6, 0.05)),
        "wall-right-open": wall_points((1.6, 4.0), (1.6, -0.05)),
        "corridor": np.concatenate([wall_points((-1, y), (12, y)) for y in (-1.2, 1.2)]),
    }[scene]
    planner = make(min_clearance_m=0.4, depth=3)
    state = state_at(1.0, -0.5, 0.4, 0.4)
    plan = planner.plan(state, np.array([8.0, 3.0, 0.4]), PointSetMap(walls))
    assert isinstance(plan, Plan)
    sequence = plan.info["sequence"]
    assert len(sequence) == 3 and sequence[0] == plan.chosen_index
    assert plan.setpoints == planner._setpoints(sequence[0], 0.4)
    setpoints = sum((planner._setpoints(k, 0.4) for k in sequence), ())
    flown, yaw = fly_from(state, setpoints)
    np.testing.assert_allclose(plan.path_world_m[: len(flown), :2], flown, atol=1e-4)
    # After the sequence: its last segment's straight extension (checked, never flown).
    rest = plan.path_world_m[len(flown):, :2]
    if planner.library.speeds_m_s[sequence[-1]] > 0:
        assert len(rest) == planner.params.extension_samples
        heading = np.array([np.cos(state.yaw_rad + yaw), np.sin(state.yaw_rad + yaw)])
        np.testing.assert_allclose(rest[-1], flown[-1] + planner.params.extension_m * heading, atol=1e-4)
    else:
        assert len(rest) == 0
    assert plan.flown_points == len(plan.setpoints) + 1
    np.testing.assert_allclose(plan.path_world_m[0], state.position_m)


def test_start_inside_the_margin_is_start_occupied():
    m = PointSetMap(wall_points((0.3, -3.0), (0.3, 3.0)))
    stop = make(min_clearance_m=0.5).plan(state_at(), np.array([5.0, 0.0, 0.4]), m)
    assert isinstance(stop, Stop) and stop.code is StopCode.START_OCCUPIED
    assert "start is within 0.500 m" in stop.reason


def test_boxed_in_yaws_in_place_or_stops_without_yaw():
    # Walls 0.6 m away all round: clear at the start, but no moving segment keeps 0.5 m.
    h = 0.6
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    m = PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))
    goal = np.array([5.0, 0.0, 0.4])
    # The local search alone (with the route, the sealed box is "goal not reachable", see the route tests).
    stop = make(min_clearance_m=0.5, yaw_in_place_rate_rad_s=0.0, route=False).plan(state_at(), goal, m)
    assert isinstance(stop, Stop) and stop.code is StopCode.NO_VALID_PATH
    plan = make(min_clearance_m=0.5, route=False).plan(state_at(), goal, m)
    assert isinstance(plan, Plan) and all(sp.vx_m_s == 0.0 for sp in plan.setpoints)
    np.testing.assert_allclose(plan.path_world_m[:, :2], 0.0, atol=1e-12)


@pytest.mark.parametrize("cost, expected", [(0.0, [1.0, -1.0]), (1.0, [1.0, 1.0])])
def test_a_yaw_in_place_is_not_reversed_at_once(cost, expected):
    """yaw_reversal_cost_m: boxed in (only yaw in place is feasible), the goal straight ahead. From
    -0.1 rad the left turn ends nearer the goal's heading; the body lags and ends at +0.1 rad, from
    where the right turn scores better: without the cost the next plan turns back (the dither
    seen on the standard suite), with it the turn goes on the way it began."""
    h = 0.6
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    m = PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))
    planner = make(min_clearance_m=0.5, route=False, depth=1, yaw_reversal_cost_m=cost)
    signs = []
    for t, yaw in ((0.0, -0.1), (1.0, 0.1)):
        plan = planner.plan(VehicleState(t, pose_2d(0.0, 0.0, 0.4, yaw)), np.array([5.0, 0.0, 0.4]), m)
        assert isinstance(plan, Plan) and all(sp.vx_m_s == 0.0 for sp in plan.setpoints)
        signs.append(float(np.sign(plan.setpoints[0].yaw_rate_rad_s)))
    assert signs == expected


def test_first_segments_the_monitor_would_stop_are_no_candidates():
    """``admissible`` (the loop passes it for the fresh plan after a collision-monitor stop): the
    plan's first setpoint is one it admits; when it admits no moving one, the plan yaws in place."""
    m = empty_map()
    goal = np.array([10.0, 0.0, 0.4])
    free = make(route=False).plan(state_at(), goal, m)
    assert isinstance(free, Plan) and free.setpoints[0].vx_m_s == 0.5  # full speed ahead when nothing is vetoed
    asked = []

    def slow_only(sp):
        asked.append(sp)
        return sp.vx_m_s <= 0.25

    plan = make(route=False).plan(state_at(), goal, m, admissible=slow_only)
    assert isinstance(plan, Plan) and 0 < plan.setpoints[0].vx_m_s <= 0.25
    assert plan.info["monitor_vetoed_first_segments"] == sum(sp.vx_m_s > 0.25 for sp in asked) > 0
    still = make(route=False).plan(state_at(), goal, m, admissible=lambda sp: sp.vx_m_s == 0.0)
    assert isinstance(still, Plan) and all(sp.vx_m_s == 0.0 for sp in still.setpoints)
    none = make(route=False, yaw_in_place_rate_rad_s=0.0).plan(state_at(), goal, m, admissible=lambda sp: False)
    assert isinstance(none, Stop) and "collision monitor would stop" in none.reason


def test_no_progress_stops_after_stall_replans():
    planner = make(stall_replans=4, route=False)
    h = 0.6
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    m = PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))
    results = [planner.plan(VehicleState(float(t), pose_2d(0.0, 0.0, 0.4, 0.0)), np.array([5.0, 0.0, 0.4]), m)
               for t in range(6)]
    kinds = [type(r).__name__ for r in results]
    assert kinds[:4] == ["Plan"] * 4, kinds
    assert isinstance(results[4], Stop) and results[4].code is StopCode.NO_PROGRESS, kinds


def test_library_has_slow_speeds_and_yaw_in_place():
    lib = make().library
    assert {0.25, 0.5} <= set(lib.speeds_m_s.tolist()) and lib.kinds.count("yaw") == 2
    with pytest.raises(Exception, match="odd"):
        HorizonParams(amplitude_count=4)


def test_moving_segments_keep_room_ahead():
    """A wall 1.3 m ahead: no moving segment ends closer than c + the extension to it, so the
    vehicle keeps room to stop and turn (the first segments straight at it are infeasible)."""
    m = PointSetMap(wall_points((1.3, -4.0), (1.3, 4.0)))
    planner = make(min_clearance_m=0.5)
    plan = planner.plan(state_at(), np.array([10.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan)
    straight_fast = [k for k in range(planner.library.count)
                     if planner.library.speeds_m_s[k] == 0.5 and not planner.library.yaw_rates_rad_s[k].any()][0]
    assert not plan.feasible[straight_fast]  # its end, 0.5 m ahead, is 0.8 m from the wall: < 0.5 + 0.5
    assert m.clearance(plan.path_world_m).min() >= 0.5
    assert isinstance(make(min_clearance_m=0.5, extension_m=0.0).plan(state_at(), np.array([10.0, 0.0, 0.4]), m), Plan)


def test_moving_segments_stay_in_observed_space():
    # Only the space ahead-left is observed; the goal lies to the right, in unobserved space.
    box = (np.array([-0.5, -0.3, -1.0]), np.array([4.0, 3.0, 3.0]))
    m = PointSetMap(np.zeros((0, 3)), known_box=box)
    goal = np.array([0.0, -6.0, 0.4])
    # Guided by the straight line (no route), so only the seen rule keeps it out of the unobserved right.
    plan = make(route=False).plan(state_at(), goal, m)
    assert isinstance(plan, Plan)
    pts = plan.path_world_m
    if make().library.speeds_m_s[plan.info["sequence"][-1]] > 0:
        pts = pts[: -make().params.extension_samples]  # the extension ahead is checked for clearance only
    away = np.linalg.norm(pts[:, :2], axis=1) > 0.25  # the vehicle's own space around the start
    assert np.all(m.known(pts[away])), "a checked point of the sequence lies in unobserved space"
    free = make(stay_in_seen=False, route=False).plan(state_at(), goal, m)
    assert not np.all(m.known(free.path_world_m[np.linalg.norm(free.path_world_m[:, :2], axis=1) > 0.25]))
