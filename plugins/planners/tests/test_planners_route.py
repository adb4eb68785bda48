"""The route through observed free space (mononav_planners.route) and its use by ``horizon``."""

from __future__ import annotations

import numpy as np

from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan, StopCode
from mononav_planners.horizon import HorizonParams, HorizonPlanner
from mononav_planners.route import plan_route

C = 0.5
HEIGHT = 0.4


def route_clearance(m, route) -> np.ndarray:
    pts = np.column_stack([route.route_xy_m, np.full(len(route.route_xy_m), HEIGHT)])
    return m.clearance(pts)


def after_flying(state, plan: Plan):
    """The state at the end of the plan's flown part, with ideal tracking."""
    end = plan.path_world_m[plan.flown_points - 1]
    yaw = state.yaw_rad + sum(sp.yaw_rate_rad_s * sp.duration_s for sp in plan.setpoints)
    return state_at(end[0], end[1], HEIGHT, yaw)


def test_route_goes_round_a_wall_in_observed_space():
    # A wall across the straight line, open above y = 1.
    m = PointSetMap(wall_points((3.0, -3.0), (3.0, 1.0)))
    route = plan_route(m, np.array([0.0, 0.0]), np.array([6.0, 0.0]), HEIGHT, C, cell_m=0.1)
    assert route.kind == "goal"
    np.testing.assert_allclose(route.route_xy_m[-1], [6.0, 0.0], atol=0.1)
    assert route.route_xy_m[:, 1].max() > 1.0 + C - 0.1, "the route must pass beyond the wall's end"
    # Lenient by half a cell diagonal at most (guidance; the local search checks exactly).
    assert route_clearance(m, route).min() >= C - 0.5 * np.sqrt(2) * 0.1 - 1e-9
    assert route.length_m > 7.0  # longer than the blocked straight line
    # The cost-to-go decreases toward the goal along the route.
    values = route.cost_to_go(route.route_xy_m)
    assert values[0] > values[len(values) // 2] > values[-1]
    np.testing.assert_allclose(values[0], route.length_m, rtol=0.05)


def test_route_refuses_unseen_cells():
    # The short way round (above the wall) is unobserved; the long way (below) is observed.
    wall = wall_points((3.0, -2.5), (3.0, 4.0))
    box = (np.array([-3.0, -5.0, -1.0]), np.array([9.0, 3.5, 3.0]))
    m = PointSetMap(wall, known_box=box)
    route = plan_route(m, np.array([0.0, 2.0]), np.array([6.0, 2.0]), HEIGHT, C, cell_m=0.1, margin_m=5.0)
    assert route.kind == "goal"
    assert route.route_xy_m[:, 1].max() <= 3.5 + 1e-9, "the route entered unobserved cells"
    assert route.route_xy_m[:, 1].min() < -2.5 - C + 0.1, "expected the observed way below the wall"
    # With everything observed the short way above is taken.
    everything = plan_route(PointSetMap(wall), np.array([0.0, 2.0]), np.array([6.0, 2.0]), HEIGHT, C, cell_m=0.1,
                            margin_m=5.0)
    assert everything.route_xy_m[:, 1].max() > 4.0 and everything.length_m < route.length_m


def test_unseen_goal_routes_to_the_observed_frontier_nearest_it():
    box = (np.array([-2.0, -3.0, -1.0]), np.array([4.0, 3.0, 3.0]))
    m = PointSetMap(np.zeros((0, 3)), known_box=box)
    route = plan_route(m, np.array([0.0, 0.0]), np.array([10.0, 1.0]), HEIGHT, C, cell_m=0.1)
    assert route.kind == "frontier"
    target = route.target_xy_m
    assert 3.7 <= target[0] <= 4.0 and abs(target[1] - 1.0) <= 0.15, target
    # Beyond the frontier, unobserved points cost more than the observed frontier.
    assert route.cost_to_go(np.array([[5.0, 1.0]]))[0] > route.cost_to_go(target[None])[0]


def test_start_cut_off_gives_no_route():
    # The start is boxed in by walls closer than c: no free cell near it.
    h = 0.3
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    m = PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))
    assert plan_route(m, np.array([0.0, 0.0]), np.array([5.0, 0.0]), HEIGHT, C, cell_m=0.1) is None


def t_intersection_map(known_x_max: float):
    """A corridor along x (|y| <= 1.25) ending at x = 5 in a crossing corridor (x in [5, 7.5])
    open to the left only; observed up to ``known_x_max``."""
    walls = [
        wall_points((-1.0, -1.25), (7.5, -1.25)),  # right wall runs on: the right arm is closed
        wall_points((-1.0, 1.25), (5.0, 1.25)),
        wall_points((7.5, -1.25), (7.5, 9.0)),  # far wall of the crossing
        wall_points((5.0, 1.25), (5.0, 9.0)),
    ]
    box = (np.array([-2.0, -2.0, -1.0]), np.array([known_x_max, 9.0, 3.0]))
    return PointSetMap(np.concatenate(walls), known_box=box)


def test_horizon_follows_the_route_round_a_t_intersection_turn():
    """Flying plan after plan (ideal tracking) in the T, the search turns left into the branch
    and reaches the goal up it; the straight line to the goal crosses the wall, so only the
    route leads there."""
    m = t_intersection_map(known_x_max=9.0)
    goal = np.array([6.25, 6.0, HEIGHT])
    planner = HorizonPlanner(HorizonParams(), Context(seed=0))
    state = state_at(0.0, 0.0, HEIGHT, 0.0)
    guidance = set()
    for step in range(60):
        plan = planner.plan(state, goal, m)
        assert isinstance(plan, Plan), plan
        assert m.clearance(plan.path_world_m).min() >= C
        guidance.add(plan.info["guidance"])
        state = after_flying(state, plan)
        if np.linalg.norm(state.position_m[:2] - goal[:2]) < 1.0:
            break
    assert np.linalg.norm(state.position_m[:2] - goal[:2]) < 1.0, f"ended at {state.position_m} after {step + 1} plans"
    assert "route:goal" in guidance, guidance


def test_horizon_stops_at_the_end_of_a_dead_end():
    """A closed corridor with the goal behind its end wall: the search flies to the reachable
    point nearest the goal and stops there with no_progress (recoveries, then landing, follow)."""
    walls = np.concatenate([
        wall_points((-1.5, -1.25), (6.0, -1.25)), wall_points((-1.5, 1.25), (6.0, 1.25)),
        wall_points((6.0, -1.25), (6.0, 1.25)), wall_points((-1.5, -1.25), (-1.5, 1.25)),
    ])
    m = PointSetMap(walls, known_box=(np.array([-1.5, -1.25, -1.0]), np.array([6.0, 1.25, 3.0])))
    goal = np.array([8.0, 0.0, HEIGHT])
    planner = HorizonPlanner(HorizonParams(), Context(seed=0))
    state = state_at(0.0, 0.0, HEIGHT, 0.0)
    for step in range(40):
        result = planner.plan(state, goal, m)
        if not isinstance(result, Plan):
            break
        assert m.clearance(result.path_world_m).min() >= C
        state = after_flying(state, result)
    assert not isinstance(result, Plan), "never stopped in the dead end"
    assert result.code is StopCode.NO_PROGRESS and "not reachable" in result.reason, result.reason
    assert state.position_m[0] > 6.0 - C - 0.6, f"stopped early at {state.position_m}"
    # Given up: after backing off 1 m (a recovery), it does not fly back into the dead end.
    back = state_at(state.position_m[0] - 1.0, state.position_m[1], HEIGHT, state.yaw_rad)
    again = planner.plan(back, goal, m)
    assert not isinstance(again, Plan) and again.code is StopCode.NO_PROGRESS


def column_points(centre_xy, radius_m: float, height_m: float = 2.0) -> np.ndarray:
    """Points on the surface of a vertical column from the floor to ``height_m``."""
    angles = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    zs = np.arange(0.0, height_m, 0.1)
    a, z = np.meshgrid(angles, zs)
    return np.column_stack([centre_xy[0] + radius_m * np.cos(a.ravel()), centre_xy[1] + radius_m * np.sin(a.ravel()),
                            z.ravel()])


def test_goal_within_c_of_a_column_routes_to_the_reachable_point_beside_it():
    """A goal 0.1 m from a column's surface cannot itself be flown to (c = 0.5 m); the reached
    cell nearest it, about 0.4 m short, becomes the route's goal when goal_radius_m allows."""
    m = PointSetMap(column_points((6.2, 0.0), 0.1))
    start, goal = np.array([0.0, 0.0]), np.array([6.0, 0.0])
    route = plan_route(m, start, goal, HEIGHT, C, cell_m=0.1, goal_radius_m=0.5)
    assert route.kind == "goal"
    target = route.target_xy_m
    assert 0.3 <= np.linalg.norm(target - goal) <= 0.5, target
    assert m.clearance(np.array([[*target, HEIGHT]]))[0] >= C - 0.5 * np.sqrt(2) * 0.1 - 1e-9
    np.testing.assert_allclose(route.route_xy_m[-1], target, atol=1e-9)
    # Without the radius (or with one too small) the same point is only the nearest reachable one.
    assert plan_route(m, start, goal, HEIGHT, C, cell_m=0.1).kind == "nearest"
    assert plan_route(m, start, goal, HEIGHT, C, cell_m=0.1, goal_radius_m=0.3).kind == "nearest"


def test_horizon_flies_up_to_a_goal_beside_a_column_without_giving_up():
    """The run ends within run.goal_tolerance_m (1 m) of a goal; a goal beside an obstacle must
    not make the planner stop as 'not reachable' when it arrives near the point beside it."""
    m = PointSetMap(np.concatenate([column_points((6.2, 0.0), 0.1),
                                    wall_points((-1.0, -1.5), (8.0, -1.5)), wall_points((-1.0, 1.5), (8.0, 1.5))]))
    goal = np.array([6.0, 0.0, HEIGHT])
    planner = HorizonPlanner(HorizonParams(), Context(seed=0))
    state = state_at(0.0, 0.0, HEIGHT, 0.0)
    for step in range(60):
        plan = planner.plan(state, goal, m)
        assert isinstance(plan, Plan), f"stopped at {state.position_m}: {plan.reason}"
        assert m.clearance(plan.path_world_m).min() >= C
        state = after_flying(state, plan)
        if np.linalg.norm(state.position_m[:2] - goal[:2]) < 0.6:
            break
    assert np.linalg.norm(state.position_m[:2] - goal[:2]) < 0.6, f"ended at {state.position_m} after {step + 1} plans"
    assert plan.info["guidance"].startswith("route:goal"), plan.info["guidance"]
