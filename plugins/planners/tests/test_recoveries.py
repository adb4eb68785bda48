"""Recoveries (yaw-scan, back-off, escape-margin): when they apply, and that the path they return
is what their setpoints fly, checked against the map (issue 16 item 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.interfaces import RecoveryRequest
from mononav_core.plugins import PluginRegistry
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import fly_setpoints, state_at
from mononav_core.types import Plan, Stop, StopCode
from mononav_maps.occupancy import OccupancyMap
from mononav_planners.recoveries.back_off import BackOffRecovery
from mononav_planners.recoveries.escape_margin import EscapeMarginRecovery
from mononav_planners.recoveries.yaw_scan import YawScanRecovery

Z = 0.4
BLOCKED = Stop("no feasible primitive", StopCode.NO_VALID_PATH)
INSIDE = Stop("the start is within 0.5 m of an occupied cell", StopCode.START_OCCUPIED)


def request(state, map, stop=BLOCKED, flown=None, attempt=0, c=0.5):
    flown = np.asarray(state.position_m)[None] if flown is None else np.asarray(flown, dtype=float)
    return RecoveryRequest(state=state, goal_world_m=np.array([10.0, 0.0, Z]), map=map, stop=stop,
                           flown_path_world_m=flown, attempt=attempt, min_clearance_m=c)


def assert_flies_its_path(plan: Plan, state):
    """Finite, positive durations, starts at the state, and the path is the integrated setpoints."""
    assert isinstance(plan, Plan) and plan.setpoints and plan.duration_s > 0
    for sp in plan.setpoints:
        values = [sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, sp.duration_s]
        assert np.all(np.isfinite(values)) and sp.duration_s > 0 and sp.height_m > 0
    path = np.asarray(plan.path_world_m)
    np.testing.assert_allclose(path[0], state.position_m, atol=1e-12)
    xy, yaw = fly_setpoints(plan.setpoints, yaw0_rad=state.yaw_rad)
    np.testing.assert_allclose(path[:, :2] - path[0, :2], xy, atol=1e-6)
    return path, yaw


def hallway_flown(length_m=2.0, n=41):
    """A straight flown path along +x ending at the origin."""
    x = np.linspace(-length_m, 0.0, n)
    return np.stack([x, np.zeros_like(x), np.full_like(x, Z)], axis=1)


def blocked_hallway():
    """Walls at y = +-0.8 and a wall across at x = 0.55: the fan ahead is blocked."""
    pts = [wall_points((-4.0, s * 0.8), (1.0, s * 0.8), spacing_m=0.05) for s in (-1, 1)]
    pts.append(wall_points((0.55, -0.8), (0.55, 0.8), spacing_m=0.05))
    return PointSetMap(np.concatenate(pts))


def test_setpoint_path_is_the_integral_of_mixed_setpoints():
    """The closed form for constant body velocity and yaw rate (arcs), against numerical integration."""
    from mononav_core.types import Setpoint
    from mononav_planners.recoveries.motion import setpoint_path

    rng = np.random.default_rng(5)
    sps = [Setpoint(rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(-1, 1) * (k % 3 != 0), Z, rng.uniform(0.05, 0.5))
           for k in range(20)]
    state = state_at(0.0, 0.0, Z, yaw_rad=-0.7)
    path = setpoint_path(state, sps)
    xy, _ = fly_setpoints(sps, yaw0_rad=-0.7, substeps=2000)
    np.testing.assert_allclose(path[:, :2], xy, atol=1e-6)


# -- registration ------------------------------------------------------------------------------
def test_the_three_recoveries_are_registered_and_refuse_unknown_keys():
    registry = PluginRegistry()
    for name, cls in [("yaw-scan", YawScanRecovery), ("back-off", BackOffRecovery), ("escape-margin", EscapeMarginRecovery)]:
        assert registry.load("recoveries", name) is cls
        with pytest.raises(ValidationError):
            cls.Params(not_a_key=1)


# -- yaw-scan ------------------------------------------------------------------------------------
def test_yaw_scan_turns_left_right_and_back_in_place_at_a_bounded_rate():
    state = state_at(0.3, -0.2, Z, yaw_rad=0.4)
    plan = YawScanRecovery().attempt(request(state, blocked_hallway()))
    path, yaw = assert_flies_its_path(plan, state)
    assert np.ptp(path, axis=0).max() < 1e-12  # in place
    assert yaw == pytest.approx(0.4, abs=1e-9)  # back at the original heading
    rates = np.array([sp.yaw_rate_rad_s for sp in plan.setpoints])
    assert np.abs(rates).max() <= 0.6 + 1e-12
    # The heading reached +75 deg then -75 deg from the start.
    heading = 0.4 + np.cumsum([sp.yaw_rate_rad_s * sp.duration_s for sp in plan.setpoints])
    assert heading.max() == pytest.approx(0.4 + math.radians(75), abs=1e-9)
    assert heading.min() == pytest.approx(0.4 - math.radians(75), abs=1e-9)


def test_yaw_scan_refuses_in_collision_out_of_attempts_or_for_other_stops():
    m = blocked_hallway()
    scan = YawScanRecovery(YawScanRecovery.Params(max_attempts=1))
    assert scan.attempt(request(state_at(0.0, 0.0, Z), m, attempt=0)) is not None
    assert scan.attempt(request(state_at(0.0, 0.0, Z), m, attempt=1)) is None
    # The second attempt turns only toward a heading that is clearly more open: none here.
    assert YawScanRecovery().attempt(request(state_at(0.0, 0.0, Z), m, attempt=1)) is None
    assert scan.attempt(request(state_at(0.52, 0.0, Z), m)) is None  # 3 cm from the wall: body radius 7 cm
    assert scan.attempt(request(state_at(0.0, 0.0, Z), m, stop=INSIDE)) is None  # not in on_codes
    assert YawScanRecovery(YawScanRecovery.Params(on_codes=["start_occupied"])).attempt(
        request(state_at(0.0, 0.0, Z), m, stop=INSIDE)) is not None
    with pytest.raises(ValidationError):
        YawScanRecovery.Params(angles_deg=[0.0])


def wall_ahead_open_on(side: int):
    """A corridor (walls at y = +-0.8) blocked at x = 1 m; the wall on ``side`` ends at x = -0.3 m,
    so the way on is an opening beside the vehicle, outside a forward camera's view."""
    return np.concatenate([
        wall_points((-3.0, -side * 0.8), (1.0, -side * 0.8), spacing_m=0.05),
        wall_points((-3.0, side * 0.8), (-0.3, side * 0.8), spacing_m=0.05),
        wall_points((1.0, -side * 0.8), (1.0, side * 0.8), spacing_m=0.05),
    ])


@pytest.mark.parametrize("side", [1, -1])
def test_after_the_scan_yaw_scan_faces_the_opening(side):
    m = PointSetMap(wall_ahead_open_on(side))
    state = state_at(0.0, 0.0, Z, yaw_rad=0.2)
    goal_other_side = np.array([10.0, -side * 3.0, Z])  # the goal is behind the wall: the opening still wins
    r = RecoveryRequest(state=state, goal_world_m=goal_other_side, map=m, stop=BLOCKED,
                        flown_path_world_m=np.asarray(state.position_m)[None], attempt=1, min_clearance_m=0.5)
    plan = YawScanRecovery().attempt(r)
    path, yaw = assert_flies_its_path(plan, state)
    assert np.ptp(path, axis=0).max() < 1e-12
    turn = yaw - 0.2
    assert np.sign(turn) == side and abs(turn) <= math.radians(75) + 1e-9
    assert plan.info["open_m"] >= plan.info["open_ahead_m"] + 0.5
    # Along the new heading the map is open for the whole look-ahead at c.
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert m.clearance(state.position_m + np.linspace(0.05, 2.0, 40)[:, None] * d).min() >= 0.5


def test_face_open_prefers_the_goal_side_when_both_are_open():
    pts = np.concatenate([wall_points((1.0, -0.4), (1.0, 0.4), spacing_m=0.05)])  # a short wall ahead only
    m = PointSetMap(pts)
    for goal_y, sign in [(3.0, 1), (-3.0, -1)]:
        r = RecoveryRequest(state=state_at(0.0, 0.0, Z), goal_world_m=np.array([5.0, goal_y, Z]), map=m, stop=BLOCKED,
                            flown_path_world_m=np.zeros((1, 3)), attempt=1, min_clearance_m=0.5)
        plan = YawScanRecovery().attempt(r)
        assert plan is not None and np.sign(plan.info["turn_rad"]) == sign


# -- back-off -----------------------------------------------------------------------------------
def test_back_off_retraces_the_flown_path_backwards_at_slow_speed():
    state = state_at(0.0, 0.0, Z)
    plan = BackOffRecovery(BackOffRecovery.Params(distance_m=0.6, speed_m_s=0.2)).attempt(
        request(state, blocked_hallway(), flown=hallway_flown()))
    path, yaw = assert_flies_its_path(plan, state)
    assert yaw == pytest.approx(0.0) and all(sp.yaw_rate_rad_s == 0.0 for sp in plan.setpoints)
    assert all(sp.vx_m_s < 0 for sp in plan.setpoints)  # body-backwards
    assert all(math.hypot(sp.vx_m_s, sp.vy_m_s) <= 0.2 + 1e-12 for sp in plan.setpoints)
    np.testing.assert_allclose(path[-1], [-0.6, 0.0, Z], atol=1e-9)
    assert np.abs(path[:, 1]).max() < 1e-9  # on the flown line


def test_back_off_is_not_spent_on_the_jitter_of_a_hover():
    """The estimate wanders a few cm while the vehicle hovers and yaws (a scan): the retreat
    still goes its distance back along where the vehicle came from."""
    rng = np.random.default_rng(3)
    jitter = np.concatenate([np.zeros((80, 2)), np.full((80, 1), Z)], axis=1)
    jitter[:, :2] += np.cumsum(rng.normal(0, 0.01, size=(80, 2)), axis=0).clip(-0.06, 0.06)
    flown = np.concatenate([hallway_flown(), jitter])
    here = jitter[-1]
    state = state_at(here[0], here[1], Z)
    plan = BackOffRecovery(BackOffRecovery.Params(distance_m=0.6)).attempt(request(state, blocked_hallway(), flown=flown))
    path, _ = assert_flies_its_path(plan, state)
    assert path[-1, 0] < -0.45 and abs(path[-1, 1]) < 0.07


def test_back_off_follows_a_bent_path_and_keeps_the_heading():
    # Flown: along +y, then turned to +x; the vehicle now heads +x at (1, 1).
    leg1 = np.stack([np.zeros(11), np.linspace(0, 1, 11), np.full(11, Z)], axis=1)
    leg2 = np.stack([np.linspace(0, 1, 11), np.ones(11), np.full(11, Z)], axis=1)
    flown = np.concatenate([leg1, leg2[1:]])
    state = state_at(1.0, 1.0, Z, yaw_rad=0.0)
    plan = BackOffRecovery(BackOffRecovery.Params(distance_m=1.5)).attempt(request(state, PointSetMap(np.zeros((0, 3))), flown=flown))
    path, _ = assert_flies_its_path(plan, state)
    np.testing.assert_allclose(path[-1], [0.0, 0.5, Z], atol=1e-9)
    assert any(sp.vy_m_s < 0 for sp in plan.setpoints)  # the second part is sideways (body right)


def test_back_off_stops_before_the_path_loses_clearance():
    # An obstacle that appeared next to the flown path 0.6 m back: the retreat ends before it.
    m = PointSetMap(np.array([[-0.6, 0.12, Z]]))
    state = state_at(0.0, 0.0, Z)
    plan = BackOffRecovery(BackOffRecovery.Params(distance_m=1.0)).attempt(request(state, m, flown=hallway_flown(), c=0.3))
    path, _ = assert_flies_its_path(plan, state)
    need = min(0.3, float(m.clearance(state.position_m[None])[0]))
    dense = np.linspace(path[0], path[-1], 200)
    assert m.clearance(dense).min() >= need - 1e-9
    assert 0.25 <= -path[-1, 0] <= 0.6 - math.sqrt(0.3**2 - 0.12**2)  # stops where c = 0.3 would break
    # Nothing safe to retrace: refused.
    wall_behind = PointSetMap(wall_points((-0.1, -1.0), (-0.1, 1.0), spacing_m=0.02))
    assert BackOffRecovery().attempt(request(state, wall_behind, flown=hallway_flown())) is None


def test_back_off_goes_further_back_on_the_next_attempt_and_respects_its_budget():
    flown = hallway_flown(3.0, 61)
    back = BackOffRecovery(BackOffRecovery.Params(distance_m=0.5, max_attempts=2))
    m = blocked_hallway()
    first = back.attempt(request(state_at(0.0, 0.0, Z), m, flown=flown))
    end = first.path_world_m[-1]
    # The loop appends the retreat to the flown path; the next attempt continues from its end.
    retreat = np.asarray(first.path_world_m)
    flown2 = np.concatenate([flown, retreat[1:]])
    second = back.attempt(request(state_at(end[0], end[1], Z), m, flown=flown2, attempt=1))
    path, _ = assert_flies_its_path(second, state_at(end[0], end[1], Z))
    np.testing.assert_allclose(path[-1], [-1.0, 0.0, Z], atol=1e-9)
    assert back.attempt(request(state_at(-1.0, 0.0, Z), m, flown=flown2, attempt=2)) is None
    assert back.attempt(request(state_at(0.0, 0.0, Z), m, flown=flown[-1:])) is None  # nothing flown


# -- escape-margin ------------------------------------------------------------------------------
def test_escape_margin_leaves_the_margin_toward_increasing_clearance():
    m = blocked_hallway()
    state = state_at(0.0, 0.55, Z, yaw_rad=0.3)  # 0.25 m from the left wall: inside c = 0.5
    plan = EscapeMarginRecovery().attempt(request(state, m, stop=INSIDE, c=0.5))
    path, yaw = assert_flies_its_path(plan, state)
    assert yaw == pytest.approx(0.3)
    clearance = m.clearance(np.linspace(path[0], path[-1], 100))
    assert np.all(np.diff(m.clearance(path)) >= -1e-9)  # never closer on the way
    assert clearance.min() >= m.clearance(path[:1])[0] - 1e-9
    assert path[-1, 1] < path[0, 1]  # away from the left wall (toward the hallway's axis)
    # The hallway is 1.6 m wide and the wall ahead 0.55 m away: the best is its mid-line, ~0.55 m.
    assert plan.info["end_clearance_m"] > 0.45


def test_escape_margin_reaches_c_in_open_space_and_only_answers_start_occupied():
    m = PointSetMap(np.array([[0.0, 0.0, Z]]))
    state = state_at(0.2, 0.0, Z)
    esc = EscapeMarginRecovery(EscapeMarginRecovery.Params(max_attempts=1))
    plan = esc.attempt(request(state, m, stop=INSIDE, c=0.4))
    path, _ = assert_flies_its_path(plan, state)
    assert plan.info["reached"] and m.clearance(path[-1:])[0] >= 0.4
    assert np.linalg.norm(path[-1, :2] - path[0, :2]) < 0.35  # a short move: only what was needed
    assert esc.attempt(request(state, m, stop=BLOCKED, c=0.4)) is None
    assert esc.attempt(request(state, m, stop=INSIDE, c=0.4, attempt=1)) is None
    assert esc.attempt(request(state_at(0.03, 0.0, Z), m, stop=INSIDE, c=0.4)) is None  # already in collision


def test_escape_margin_on_an_occupancy_map():
    """The same on a real backend (conservative clearance, 5 cm cells)."""
    pts = wall_points((-2.0, 0.6), (2.0, 0.6), spacing_m=0.02)
    pts = np.concatenate([pts + [0, 0, dz] for dz in np.arange(-0.3, 0.31, 0.05)])
    m = OccupancyMap.from_occupied_points(pts, OccupancyMap.Params(voxel_size_m=0.05))
    state = state_at(0.0, 0.35, Z)
    plan = EscapeMarginRecovery().attempt(request(state, m, stop=INSIDE, c=0.5))
    path, _ = assert_flies_its_path(plan, state)
    assert m.clearance(path[-1:])[0] >= 0.5 and path[-1, 1] < 0.35
