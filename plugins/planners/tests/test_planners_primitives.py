"""The ``primitives`` planner: library geometry, eq. (2) selection, presets, config errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from mononav_core.config import validate_model
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context
from mononav_core.testing.fakes import PointSetMap, wall_points
from mononav_core.testing.planners import PlannerContract, empty_map, fly_setpoints, state_at
from mononav_core.types import Plan, Stop, StopCode
from mononav_planners.primitive_library import build_library, heading_rad
from mononav_planners.primitives import MotionPrimitivePlanner, PrimitivesParams


def make(seed=0, **params):
    return MotionPrimitivePlanner(PrimitivesParams(**params), Context(seed=seed))


class TestPrimitivesHardwareContract(PlannerContract):
    clearance_tolerance_m = 0.0  # path points are exactly the checked points
    straight_tolerance_m = 1e-9

    @pytest.fixture
    def make_planner(self):
        return lambda seed=0: make(seed, preset="paper-hardware")


class TestPrimitivesComparisonContract(PlannerContract):
    clearance_tolerance_m = 0.0
    straight_tolerance_m = 1e-9
    wall_distance_m = 1.3

    @pytest.fixture
    def make_planner(self):
        return lambda seed=0: make(seed, preset="paper-comparison")


# -- library geometry ---------------------------------------------------------------------------
def test_library_matches_closed_form_heading_and_positions():
    lib = build_library(0.5, 0.7, 1.0, 11, 11, 1.0, 5, 10.0)
    for k, A in enumerate(lib.amplitudes_rad_s):
        for j, t in enumerate(lib.sample_times_s):
            x = quad(lambda s: 0.5 * np.cos(heading_rad(A, 1.0, s)), 0, t, epsabs=1e-13, epsrel=1e-13)[0]
            y = quad(lambda s: 0.5 * np.sin(heading_rad(A, 1.0, s)), 0, t, epsabs=1e-13, epsrel=1e-13)[0]
            np.testing.assert_allclose(lib.points_body_m[k, j, :2], [x, y], atol=1e-6)
        # Setpoint boundaries: integrating the averaged yaw rates reproduces psi(t) exactly.
        boundaries = np.concatenate([[0.0], np.cumsum(lib.setpoint_durations_s)])
        psi = np.concatenate([[0.0], np.cumsum(lib.setpoint_yaw_rates_rad_s[k] * lib.setpoint_durations_s)])
        np.testing.assert_allclose(psi, heading_rad(A, 1.0, boundaries), atol=1e-12)
    # Heading closed form against the integral of the commanded profile A sin(pi t / T).
    A, T = 0.7, 1.3
    for t in (0.1, 0.5, 1.3):
        integral = quad(lambda s: A * np.sin(np.pi * s / T), 0, t)[0]
        assert abs(heading_rad(A, T, t) - integral) < 1e-9


def test_extension_is_straight_at_the_final_heading_and_not_flown():
    lib = build_library(0.5, 0.7, 1.0, 7, 11, 1.0, 5, 10.0)
    for k in range(lib.count):
        end = lib.points_body_m[k, lib.flown_points - 1, :2]
        ext = lib.points_body_m[k, lib.flown_points:, :2]
        psi = lib.final_headings_rad[k]
        d = ext - end
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), [0.2, 0.4, 0.6, 0.8, 1.0], atol=1e-12)
        np.testing.assert_allclose(np.arctan2(d[:, 1], d[:, 0]), psi, atol=1e-12)


def test_flown_setpoints_follow_the_checked_path():
    planner = make(preset="paper-comparison")
    for k in range(planner.library.count):
        setpoints = planner._setpoints(k, 0.4)
        assert all(sp.vy_m_s == 0.0 and sp.vx_m_s == 0.5 for sp in setpoints)
        flown, psi = fly_setpoints(setpoints)
        checked = planner.library.points_body_m[k, planner.library.flown_points - 1, :2]
        assert np.linalg.norm(flown[-1] - checked) < 1e-3  # 0.3 mm at 10 Hz: piecewise-constant yaw rate
        assert abs(psi - planner.library.final_headings_rad[k]) < 1e-9
    assert len(setpoints) == 10 and all(abs(sp.duration_s - 0.1) < 1e-12 for sp in setpoints)


def test_library_is_computed_once_and_placed_rigidly():
    planner = make(preset="paper-comparison")
    before = planner.library.points_body_m.copy()
    state = state_at(3.0, -2.0, 0.7, 1.1)
    paths = planner.candidates_world_m(state)
    planner.plan(state, np.array([10.0, 0.0, 0.7]), empty_map())
    np.testing.assert_array_equal(planner.library.points_body_m, before)
    # Pairwise distances within each primitive are preserved (a rigid motion).
    d_body = np.linalg.norm(before[:, 1:, :2] - before[:, :-1, :2], axis=2)
    d_world = np.linalg.norm(paths[:, 1:] - paths[:, :-1], axis=2)
    np.testing.assert_allclose(d_world, d_body, atol=1e-12)
    np.testing.assert_allclose(paths[:, 0], np.tile([3.0, -2.0, 0.7], (paths.shape[0], 1)))


# -- selection (eq. 2) ------------------------------------------------------------------------------
def test_selection_is_eq2_closest_approach_among_feasible():
    planner = make(preset="paper-comparison")
    state = state_at()
    goal = np.array([1.0, 3.0, 0.4])
    wall = PointSetMap(wall_points((1.3, -4.0), (1.3, 0.05)))
    plan = planner.plan(state, goal, wall)
    assert isinstance(plan, Plan)
    cands = plan.candidates
    clear = wall.clearance(cands.reshape(-1, 3)).reshape(cands.shape[:2]).min(axis=1)
    feasible = clear >= 0.2
    np.testing.assert_array_equal(plan.feasible, feasible)
    score = np.linalg.norm(cands - goal, axis=2).min(axis=1)
    best = np.flatnonzero(feasible)[np.argmin(score[feasible])]
    assert plan.chosen_index == best
    np.testing.assert_array_equal(plan.path_world_m, cands[best])


def test_no_goal_takes_the_largest_clearance():
    planner = make(preset="paper-comparison")
    state = state_at()
    # A pole ahead and slightly right: the primitive keeping farthest from it turns left.
    m = PointSetMap(wall_points((1.6, -0.3), (1.6, -0.35)))
    plan = planner.plan(state, None, m)
    clear = m.clearance(plan.candidates.reshape(-1, 3)).reshape(plan.candidates.shape[:2]).min(axis=1)
    assert plan.chosen_index == int(np.argmax(clear))
    assert plan.info["amplitude_rad_s"] > 0
    # In open space every clearance is capped equal: the tie goes to the straight primitive.
    assert make(preset="paper-comparison").plan(state, None, empty_map()).chosen_index == 5


def test_symmetric_tie_is_deterministic_and_straight():
    planner = make(preset="paper-hardware")
    # Goal straight ahead: symmetric primitives tie, the straight one is best.
    plan = planner.plan(state_at(), np.array([10.0, 0.0, 0.4]), empty_map())
    assert plan.chosen_index == planner.library.straight_index
    assert all(sp.yaw_rate_rad_s == 0.0 for sp in plan.setpoints)


def test_stop_reports_candidates_and_reason():
    planner = make(preset="paper-hardware")
    stop = planner.plan(state_at(), np.array([10.0, 0.0, 0.4]), PointSetMap(wall_points((0.8, -3), (0.8, 3))))
    assert isinstance(stop, Stop) and stop.code is StopCode.NO_VALID_PATH
    assert "no feasible primitive" in stop.reason and "0.5 m" in stop.reason
    assert stop.candidates.shape == (7, 16, 3) and not stop.feasible.any()


def test_start_inside_the_margin_is_start_occupied():
    stop = make(preset="paper-hardware").plan(state_at(), np.array([10.0, 0.0, 0.4]),
                                              PointSetMap(wall_points((0.3, -3), (0.3, 3))))
    assert isinstance(stop, Stop) and stop.code is StopCode.START_OCCUPIED
    assert "start is within 0.5 m" in stop.reason


def test_unknown_space_counts_under_the_occupied_policy():
    planner = make(preset="paper-comparison")
    state = state_at()
    goal = np.array([3.0, -3.0, 0.4])  # to the right, where the map has seen nothing
    box = (np.array([-1.0, -0.02, 0.0]), np.array([3.0, 3.0, 2.0]))
    occupied = PointSetMap(np.zeros((0, 3)), unknown_policy="occupied", known_box=box)
    free = PointSetMap(np.zeros((0, 3)), unknown_policy="free", known_box=box)
    straight = planner.library.straight_index
    cautious = planner.plan(state, goal, occupied)
    assert not cautious.feasible[:straight].any() and cautious.feasible[straight:].all()
    assert cautious.chosen_index == straight
    assert planner.plan(state, goal, free).chosen_index == 0  # hardest right turn


# -- height ---------------------------------------------------------------------------------------
def test_height_holds_the_state_or_follows_the_param():
    held = make().plan(state_at(z_m=0.63), np.array([5.0, 0.0, 0.6]), empty_map())
    assert all(sp.height_m == 0.63 for sp in held.setpoints)
    assert np.allclose(held.path_world_m[:, 2], 0.63)
    fixed = make(height_m=0.8).plan(state_at(z_m=0.63), np.array([5.0, 0.0, 0.6]), empty_map())
    assert all(sp.height_m == 0.8 for sp in fixed.setpoints)
    assert fixed.path_world_m[0, 2] == 0.63 and np.allclose(fixed.path_world_m[fixed.flown_points - 1:, 2], 0.8)


# -- config ---------------------------------------------------------------------------------------
def test_presets_fill_unset_keys_and_explicit_keys_win():
    hw = PrimitivesParams()
    assert (hw.duration_s, hw.speed_m_s, hw.amplitude_count, hw.max_yaw_rate_rad_s, hw.min_clearance_m) == (1.0, 0.5, 7, 0.7, 0.5)
    cmp_ = PrimitivesParams(preset="paper-comparison")
    assert (cmp_.amplitude_count, cmp_.min_clearance_m) == (11, 0.2)
    over = PrimitivesParams(preset="paper-comparison", min_clearance_m=0.35, amplitude_count=5)
    assert (over.amplitude_count, over.min_clearance_m, over.speed_m_s) == (5, 0.35, 0.5)
    # The resolved dump round-trips.
    assert PrimitivesParams(**over.model_dump()) == over
    lib = make(preset="paper-hardware").library
    np.testing.assert_allclose(lib.amplitudes_rad_s, np.linspace(-0.7, 0.7, 7))


@pytest.mark.parametrize(
    "body, key, words",
    [
        ({"amplitude_count": 6}, "amplitude_count", "odd"),
        ({"speed_m_s": 0}, "speed_m_s", "greater than 0"),
        ({"speed_m_s": -1.0}, "speed_m_s", "greater than 0"),
        ({"duration_s": 0.0}, "duration_s", "greater than 0"),
        ({"preset": "paper"}, "preset", "paper-hardware"),
        ({"colision_check": "exact"}, "colision_check", "did you mean 'collision_check'"),
        ({"collision_check": "fast"}, "collision_check", "sampled"),
        ({"extension_samples": 0}, "planner", "extension_samples"),
    ],
)
def test_bad_params_are_one_line_config_errors(body, key, words, tmp_path):
    with pytest.raises(ConfigError) as err:
        validate_model(PrimitivesParams, body, "planner", tmp_path)
    message = str(err.value)
    assert "\n" not in message and key in message and words in message, message


def test_bad_goal_and_state_raise_value_errors():
    planner = make()
    with pytest.raises(ValueError, match="goal_world_m"):
        planner.plan(state_at(), [1.0, float("nan"), 0.4], empty_map())
    bad = state_at()
    bad.T_world_body[0, 3] = np.inf
    with pytest.raises(ValueError, match="T_world_body"):
        planner.plan(bad, None, empty_map())
