"""The ``rrtstar`` planner (OMPL): contract, obstacle avoidance, seeds, goals, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.config import validate_model
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import PlannerContract, empty_map, fly_setpoints, state_at
from mononav_core.types import Plan, Stop
from mononav_planners.ompl_solver import OMPL_PLANNERS
from mononav_planners.path_follower import PolylinePath
from mononav_planners.rrtstar import RRTStarParams, RRTStarPlanner

# Small budgets keep the suite fast; the state-check budget makes results reproducible.
FAST = dict(min_clearance_m=0.2, time_budget_s=2.0, max_state_checks=10000)


def make(seed=0, **params):
    return RRTStarPlanner(RRTStarParams(**{**FAST, **params}), Context(seed=seed))


class TestRRTStarContract(PlannerContract):
    wall_distance_m = 1.2
    wall_overlap_m = 0.4

    # The contract's one-plan checks (a goal to the left gives a leftward flown end) are about
    # the tree and the follower's motion; the default's yaw in place first (turn_in_place_rad) can
    # spend a whole plan turning: test_a_sharp_turn_yaws_in_place_first covers it.
    @pytest.fixture
    def make_planner(self):
        return lambda seed=0: make(seed, turn_in_place_rad=None)


def test_a_sharp_turn_yaws_in_place_first():
    """turn_in_place_rad (default 0.5): a goal 83 degrees to the left is first turned toward in
    place (no velocity while the path's direction is more than 0.5 rad off), then flown with the
    motion within the camera's view; without it the follower slides sideways at once."""
    from mononav_core.testing.planners import empty_map, fly_setpoints, state_at

    state = state_at(z_m=0.4)
    goal = np.array([1.0, 8.0, 0.4])
    turned = make(0).plan(state, goal, empty_map())
    sliding = make(0, turn_in_place_rad=None).plan(state, goal, empty_map())
    assert isinstance(turned, Plan) and isinstance(sliding, Plan)
    assert turned.setpoints[0].vx_m_s == turned.setpoints[0].vy_m_s == 0.0 and turned.setpoints[0].yaw_rate_rad_s > 0
    assert abs(sliding.setpoints[0].vy_m_s) > 0.1  # sideways, out of the 62 degree view
    # Every moving setpoint of the turned plan goes within 0.5 rad of where the body faces.
    psi = 0.0
    for sp in turned.setpoints:
        if abs(sp.vx_m_s) + abs(sp.vy_m_s) > 1e-9:
            assert abs(np.arctan2(sp.vy_m_s, sp.vx_m_s)) <= 0.5 + abs(sp.yaw_rate_rad_s) * sp.duration_s
        psi += sp.yaw_rate_rad_s * sp.duration_s
    assert psi > 0.4
    # What is flown is still the checked path: the boundary points, yaw steps repeating theirs.
    end, _ = fly_setpoints(turned.setpoints)
    np.testing.assert_allclose(end[-1], turned.path_world_m[turned.flown_points - 1, :2] - state.position_m[:2], atol=1e-6)


def _segment_clearance(path: np.ndarray, m: PointSetMap, step=0.01) -> float:
    poly = PolylinePath(path)
    s = np.arange(0.0, poly.length_m + step, step)
    return float(m.clearance(np.array([poly.at(v) for v in s])).min())


BLOCK = PointSetMap(np.concatenate([wall_points((1.5, y0), (1.5, y0 + 0.0), spacing_m=0.05) for y0 in np.arange(-1.0, 1.0001, 0.05)]))


def test_finds_a_path_around_an_obstacle_and_never_through_it():
    m = BLOCK  # a 2 m wide wall across the straight line to the goal
    planner = make(3)
    plan = planner.plan(state_at(), np.array([3.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan)
    assert plan.info["exact_solution"]
    path = plan.candidates[0]
    # Densely sampled, the whole path (not only its vertices) keeps the clearance, up to the
    # motion-check resolution (c / 2 = 0.1 m spacing -> at most 0.05 m between checks).
    assert _segment_clearance(path, m) >= 0.2 - 0.05
    assert np.abs(path[:, 1]).max() > 1.0  # it went around the end of the wall
    assert np.linalg.norm(path[-1, :2] - [3.0, 0.0]) <= 0.1 + 1e-9


def test_same_seed_same_path_other_seed_other_path():
    goal = np.array([3.0, 0.0, 0.4])
    a = make(5).plan(state_at(), goal, BLOCK)
    b = make(5).plan(state_at(), goal, BLOCK)
    c = make(6).plan(state_at(), goal, BLOCK)
    assert a.info["stopped_by"] == "state_checks"  # the reproducible budget ended the search
    np.testing.assert_array_equal(a.path_world_m, b.path_world_m)
    assert a.setpoints == b.setpoints
    assert a.info["seed"] != c.info["seed"]
    assert not (a.path_world_m.shape == c.path_world_m.shape and np.array_equal(a.path_world_m, c.path_world_m))


def test_successive_replans_use_fresh_but_reproducible_seeds():
    p, q = make(2), make(2)
    seeds_p = [p.plan(state_at(), np.array([3.0, 0.0, 0.4]), empty_map()).info["seed"] for _ in range(3)]
    seeds_q = [q.plan(state_at(), np.array([3.0, 0.0, 0.4]), empty_map()).info["seed"] for _ in range(3)]
    assert seeds_p == seeds_q and len(set(seeds_p)) == 3


SOLID_BLOCK = np.array([[x, y, z] for x in np.arange(2.6, 3.41, 0.05) for y in np.arange(-0.4, 0.41, 0.05) for z in (0.2, 0.4, 0.6)])


def test_goal_inside_an_obstacle_plans_to_the_closest_reachable_point():
    # A solid block around the goal: the planner heads for the nearest valid point instead
    # (without the stand-off, for the plain rule).
    m = PointSetMap(SOLID_BLOCK)
    plan = make(1, substitute_standoff_m=0.0).plan(state_at(), np.array([3.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan)
    assert plan.info["goal_substituted"]
    end = np.array(plan.info["goal_world_m"])
    assert m.clearance(end[None])[0] >= 0.2
    assert 0.2 <= np.linalg.norm(end[:2] - [3.0, 0.0]) <= 0.4 + 0.2 + 0.1  # just outside the block
    assert np.linalg.norm(plan.candidates[0][-1, :2] - end[:2]) <= 0.1 + 1e-9


def test_a_stand_in_goal_keeps_the_stand_off_from_the_block():
    # The default stand-off: a stand-in keeps c + 0.5 m (0.7 m here) from the block, so a vehicle
    # pressing toward a goal behind a wall stops well short of where the map puts the wall.
    m = PointSetMap(SOLID_BLOCK)
    plan = make(1).plan(state_at(), np.array([3.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan) and plan.info["goal_substituted"]
    end = np.array(plan.info["goal_world_m"])
    assert m.clearance(end[None])[0] >= 0.7 - 1e-9
    assert np.linalg.norm(end[:2] - [3.0, 0.0]) <= 0.4 + 0.7 + 0.15  # the nearest such point
    # In a corridor too narrow for the stand-off anywhere, the plain nearest valid point is used.
    solid_y = [y for y in np.arange(0.45, 2.6, 0.1)]
    sides = np.array([[x, sign * y, z] for x in np.arange(-2.5, 5.51, 0.1) for y in solid_y for sign in (-1, 1)
                      for z in (0.2, 0.4, 0.6)])
    narrow = PointSetMap(np.concatenate([SOLID_BLOCK, sides]))
    tight = make(1).plan(state_at(), np.array([3.0, 0.0, 0.4]), narrow)
    assert isinstance(tight, Plan) and tight.info["goal_substituted"]
    assert 0.2 <= np.linalg.norm(np.array(tight.info["goal_world_m"])[:2] - [3.0, 0.0]) <= 0.4 + 0.2 + 0.1


def test_goal_in_unknown_space_under_the_occupied_policy():
    box = (np.array([-1.0, -1.5, 0.0]), np.array([2.0, 1.5, 2.0]))
    m = PointSetMap(np.zeros((0, 3)), unknown_policy="occupied", known_box=box)
    plan = make(1).plan(state_at(), np.array([6.0, 0.0, 0.4]), m)
    assert isinstance(plan, Plan) and plan.info["goal_substituted"]
    assert plan.info["goal_world_m"][0] == pytest.approx(2.0, abs=0.11)  # the frontier
    assert m.known(plan.path_world_m).all()


def test_unreachable_valid_goal_stops():
    h = 0.9
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    room = PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))
    stop = make(0, max_state_checks=1500).plan(state_at(), np.array([4.0, 0.0, 0.4]), room)
    assert isinstance(stop, Stop) and "no collision-free path" in stop.reason


def test_start_in_collision_stops():
    stop = make().plan(state_at(), np.array([4.0, 0.0, 0.4]), PointSetMap(np.array([[0.1, 0.0, 0.4]])))
    assert isinstance(stop, Stop) and "start" in stop.reason


def test_three_dimensional_planning_goes_over_a_low_wall():
    # A low, very wide wall: in 3D the short way is over it.
    wall = PointSetMap(wall_points((1.5, -6.0), (1.5, 6.0), z_range=(0.0, 0.8), spacing_m=0.05))
    plan = make(4, dimensions=3, z_range_m=(0.2, 1.6), max_state_checks=6000).plan(
        state_at(), np.array([3.0, 0.0, 0.4]), wall
    )
    assert isinstance(plan, Plan)
    path = plan.candidates[0]
    assert path[:, 2].max() >= 0.8 + 0.2 - 0.05
    assert _segment_clearance(path, wall) >= 0.15
    assert {round(sp.height_m, 6) for sp in plan.setpoints} != {0.4}  # the follower climbs


def test_follower_setpoints_fly_the_path():
    plan = make(3).plan(state_at(), np.array([3.0, 0.0, 0.4]), BLOCK)
    flown, _ = fly_setpoints(plan.setpoints)
    x, y = flown[-1]
    end = plan.path_world_m[plan.flown_points - 1]
    assert np.hypot(x - end[0], y - end[1]) < 1e-4
    assert plan.duration_s == pytest.approx(1.0)
    assert all(abs(sp.yaw_rate_rad_s) <= 1.0 + 1e-12 for sp in plan.setpoints)


@pytest.mark.parametrize("name", OMPL_PLANNERS)
def test_every_listed_ompl_planner_runs(name):
    plan = make(0, planner=name, time_budget_s=0.1, max_state_checks=2000, simplify=False).plan(
        state_at(), np.array([2.0, 0.0, 0.4]), empty_map()
    )
    # Every planner gets the easy query right (an approximate answer to a valid goal is a Stop).
    assert isinstance(plan, (Plan, Stop))
    if isinstance(plan, Plan):
        assert plan.info["planner"] == name and np.all(np.isfinite(plan.path_world_m))


def test_listed_planners_exist_in_ompl():
    from ompl import geometric as og

    for name in OMPL_PLANNERS:
        assert hasattr(og, name), name


@pytest.mark.parametrize(
    "body, key, words",
    [
        ({"planner": "RRTStar"}, "planner", "did you mean 'RRTstar'"),
        ({"planner": "Dijkstra"}, "planner", "valid: AORRTC"),
        ({"speed_m_s": 0.0}, "speed_m_s", "greater than 0"),
        ({"time_budget_s": -1}, "time_budget_s", "greater than 0"),
        ({"replan_period_s": 0}, "replan_period_s", "greater than 0"),
        ({"dimensions": 4}, "dimensions", "2"),
        ({"z_range_m": [1.0, 0.5]}, "planner", "low < high"),
        ({"collision_check": "precise"}, "collision_check", "exact"),
    ],
)
def test_bad_params_are_one_line_config_errors(body, key, words, tmp_path):
    with pytest.raises(ConfigError) as err:
        validate_model(RRTStarParams, body, "planner", tmp_path)
    message = str(err.value)
    assert "\n" not in message and key in message and words in message, message
