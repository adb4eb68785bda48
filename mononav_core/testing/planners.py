"""Contract suite for planners: behaviour every :class:`~mononav_core.interfaces.Planner` must show.

Use it from a plugin's tests::

    from mononav_core.testing.planners import PlannerContract

    class TestMyPlanner(PlannerContract):
        @pytest.fixture
        def make_planner(self):
            return lambda seed=0: MyPlanner(MyPlanner.Params(min_clearance_m=0.3), Context(seed=seed))

The scenes are built from exact analytic obstacles (:class:`PointSetMap`, :func:`wall_points`)
in the world frame, with the vehicle at the origin heading +x unless a test moves it. The class
attributes below size the scenes; a planner whose plans look less far ahead than the defaults
assume (MonoNav's primitives see about 1.5 m) can override them.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

import numpy as np
import pytest

from ..geometry import pose_2d, transform_points
from ..interfaces import MapBackend, Planner
from ..types import Plan, Setpoint, Stop, VehicleState
from .fakes import PointSetMap, wall_points

__all__ = ["state_at", "empty_map", "flown_end_body", "fly_setpoints", "PlannerContract"]


def state_at(x_m: float = 0.0, y_m: float = 0.0, z_m: float = 0.4, yaw_rad: float = 0.0) -> VehicleState:
    return VehicleState(0.0, pose_2d(x_m, y_m, z_m, yaw_rad))


def empty_map(**kwargs: Any) -> PointSetMap:
    return PointSetMap(np.zeros((0, 3)), **kwargs)


def flown_end_body(plan: Plan, state: VehicleState) -> np.ndarray:
    """Last flown point of ``plan`` in the state's level body frame (x forward, y left)."""
    path = np.asarray(plan.path_world_m)
    n = plan.flown_points if plan.flown_points and plan.flown_points > 0 else len(path)
    d = path[n - 1, :2] - state.position_m[:2]
    c, s = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def fly_setpoints(setpoints: Sequence[Setpoint], yaw0_rad: float = 0.0, substeps: int = 200) -> tuple[np.ndarray, float]:
    """Integrate hover setpoints (constant body velocity and yaw rate each) from the origin.

    Returns the (len(setpoints) + 1, 2) x, y after each setpoint and the final yaw; the midpoint
    heading per substep makes it exact to O(h^2) for what the planners' tests compare (< 1 mm).
    """
    x, y, psi = 0.0, 0.0, float(yaw0_rad)
    out = [(x, y)]
    for sp in setpoints:
        h = sp.duration_s / substeps
        for _ in range(substeps):
            mid = psi + 0.5 * sp.yaw_rate_rad_s * h
            x += h * (sp.vx_m_s * np.cos(mid) - sp.vy_m_s * np.sin(mid))
            y += h * (sp.vx_m_s * np.sin(mid) + sp.vy_m_s * np.cos(mid))
            psi += sp.yaw_rate_rad_s * h
        out.append((x, y))
    return np.array(out), psi


class PlannerContract:
    """Base test class: subclass it and provide the ``make_planner`` fixture (``seed -> Planner``)."""

    #: Flight height of every scene (m).
    height_m = 0.4
    #: Wall-ahead scene: distance of the wall in front of the vehicle (m).
    wall_distance_m = 1.6
    #: Wall-ahead scene: how far the wall reaches past the vehicle's axis toward the open side (m).
    wall_overlap_m = 0.05
    #: Enclosed scene: half-size of the square room around the vehicle (m).
    enclosure_half_size_m = 0.9
    #: Path points may come this much closer than the required clearance (a planner whose path
    #: points are exactly its checked points should set 0).
    clearance_tolerance_m = 0.05
    #: Lateral tolerance of "straight ahead" in the open corridor (m).
    straight_tolerance_m = 0.1

    @pytest.fixture
    def make_planner(self) -> Callable[..., Planner[Any]]:
        raise NotImplementedError("a PlannerContract subclass must provide the make_planner fixture")

    # -- scenes -------------------------------------------------------------------------------
    def corridor(self, c: float) -> PointSetMap:
        half = c + 0.8
        walls = [wall_points((-1.0, side * half), (12.0, side * half), spacing_m=0.1) for side in (-1, 1)]
        return PointSetMap(np.concatenate(walls))

    def wall_ahead(self, open_side: int) -> np.ndarray:
        """Wall points across the way, leaving ``open_side`` (+1 left, -1 right) open."""
        # From far on the closed side to just past the axis on the open side.
        closed_end = (self.wall_distance_m, -open_side * 4.0)
        open_end = (self.wall_distance_m, open_side * self.wall_overlap_m)
        return wall_points(closed_end, open_end)

    def enclosure(self) -> PointSetMap:
        h = self.enclosure_half_size_m
        corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
        return PointSetMap(np.concatenate([wall_points(a, b) for a, b in zip(corners[:-1], corners[1:])]))

    def goal(self, x_m: float, y_m: float) -> np.ndarray:
        return np.array([x_m, y_m, self.height_m])

    # -- checks -------------------------------------------------------------------------------
    def assert_well_formed(self, plan: Optional[Plan | Stop], state: VehicleState) -> None:
        assert isinstance(plan, Plan), f"expected a Plan, got {plan!r}"
        assert len(plan.setpoints) > 0
        for sp in plan.setpoints:
            assert isinstance(sp, Setpoint)
            values = [sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, sp.duration_s]
            assert all(np.isfinite(values)), f"non-finite setpoint {sp}"
            assert sp.duration_s > 0, f"setpoint duration must be positive: {sp}"
            assert sp.height_m > 0
        path = np.asarray(plan.path_world_m)
        assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2
        assert np.all(np.isfinite(path))
        np.testing.assert_allclose(path[0], state.position_m, atol=1e-9, err_msg="the path must start at the state")
        assert plan.flown_points == -1 or 1 <= plan.flown_points <= len(path)

    def assert_clear(self, plan: Plan, map_backend: MapBackend[Any], planner: Planner[Any]) -> None:
        clearance = map_backend.clearance(np.asarray(plan.path_world_m))
        need = planner.required_clearance_m - self.clearance_tolerance_m
        assert clearance.min() >= need - 1e-9, f"path comes within {clearance.min():.3f} m of an obstacle"

    # -- the contract ---------------------------------------------------------------------------
    def test_required_clearance_is_non_negative(self, make_planner: Callable[..., Planner[Any]]) -> None:
        assert make_planner(0).required_clearance_m >= 0

    def test_open_corridor_goes_toward_the_goal(self, make_planner: Callable[..., Planner[Any]]) -> None:
        planner = make_planner(0)
        state = state_at(z_m=self.height_m)
        m = self.corridor(planner.required_clearance_m)
        plan = planner.plan(state, self.goal(10.0, 0.0), m)
        self.assert_well_formed(plan, state)
        assert isinstance(plan, Plan)  # checked above; tells the type checker
        self.assert_clear(plan, m, planner)
        end = flown_end_body(plan, state)
        assert end[0] > 0.1, f"no progress toward the goal: flown end {end}"
        assert abs(end[1]) <= self.straight_tolerance_m, f"open corridor should go straight, flown end {end}"

    @pytest.mark.parametrize("open_side", [1, -1], ids=["left-open", "right-open"])
    def test_wall_ahead_turns_to_the_open_side(self, make_planner: Callable[..., Planner[Any]], open_side: int) -> None:
        planner = make_planner(0)
        state = state_at(z_m=self.height_m)
        m = PointSetMap(self.wall_ahead(open_side))
        plan = planner.plan(state, self.goal(10.0, 0.0), m)
        self.assert_well_formed(plan, state)
        assert isinstance(plan, Plan)  # checked above; tells the type checker
        self.assert_clear(plan, m, planner)
        end = flown_end_body(plan, state)
        assert open_side * end[1] > 0.02, f"expected a turn to the {'left' if open_side > 0 else 'right'}, flown end {end}"

    def test_plan_follows_the_state_pose(self, make_planner: Callable[..., Planner[Any]]) -> None:
        """The wall-ahead scene moved and rotated with the vehicle gives the same body-frame turn."""
        planner = make_planner(0)
        state = state_at(2.0, -1.0, self.height_m, 0.5 * np.pi + 0.3)
        T = state.T_world_body.copy()
        T[2, 3] = 0.0  # the wall stands on the floor
        m = PointSetMap(transform_points(T, self.wall_ahead(1)))
        goal = transform_points(T, self.goal(10.0, 0.0)[None])[0]
        plan = planner.plan(state, goal, m)
        self.assert_well_formed(plan, state)
        assert isinstance(plan, Plan)  # checked above; tells the type checker
        self.assert_clear(plan, m, planner)
        assert flown_end_body(plan, state)[1] > 0.02

    def test_enclosed_stops_with_a_reason(self, make_planner: Callable[..., Planner[Any]]) -> None:
        planner = make_planner(0)
        state = state_at(z_m=self.height_m)
        result = planner.plan(state, self.goal(10.0, 0.0), self.enclosure())
        assert isinstance(result, Stop), f"expected Stop in an enclosure, got {type(result).__name__}"
        assert isinstance(result.reason, str) and result.reason.strip()

    def test_goal_to_the_left_goes_left(self, make_planner: Callable[..., Planner[Any]]) -> None:
        planner = make_planner(0)
        state = state_at(z_m=self.height_m)
        plan = planner.plan(state, self.goal(1.0, 8.0), empty_map())
        self.assert_well_formed(plan, state)
        assert isinstance(plan, Plan)  # checked above; tells the type checker
        end = flown_end_body(plan, state)
        assert end[1] > 0.05 and end[1] > -end[1], f"expected a leftward plan, flown end {end}"

    def test_no_goal_gives_a_plan_in_open_space(self, make_planner: Callable[..., Planner[Any]]) -> None:
        planner = make_planner(0)
        state = state_at(z_m=self.height_m)
        plan = planner.plan(state, None, self.corridor(planner.required_clearance_m))
        self.assert_well_formed(plan, state)

    def test_deterministic_for_a_seed(self, make_planner: Callable[..., Planner[Any]]) -> None:
        state = state_at(z_m=self.height_m)
        m = PointSetMap(self.wall_ahead(1))
        a = make_planner(7).plan(state, self.goal(10.0, 0.0), m)
        b = make_planner(7).plan(state, self.goal(10.0, 0.0), m)
        assert type(a) is type(b)
        if isinstance(a, Plan) and isinstance(b, Plan):  # (the same type, asserted above)
            assert a.setpoints == b.setpoints
            np.testing.assert_array_equal(a.path_world_m, b.path_world_m)

    def test_straight_plan_flies_straight_ahead(self, make_planner: Callable[..., Planner[Any]]) -> None:
        planner = make_planner(0)
        state = state_at(1.0, 2.0, self.height_m, 0.7)
        plan = planner.straight_plan(state)
        self.assert_well_formed(plan, state)
        assert isinstance(plan, Plan)  # checked above; tells the type checker
        assert all(abs(sp.yaw_rate_rad_s) < 1e-9 and abs(sp.vy_m_s) < 1e-9 for sp in plan.setpoints)
        end = flown_end_body(plan, state)
        assert end[0] > 0.1 and abs(end[1]) < 1e-6

    @pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.4], [np.inf, 1.0, 0.4], [1.0, 2.0]], ids=["nan", "inf", "short"])
    def test_bad_goal_is_a_value_error(self, make_planner: Callable[..., Planner[Any]], bad: Any) -> None:
        with pytest.raises(ValueError, match="goal"):
            make_planner(0).plan(state_at(z_m=self.height_m), np.array(bad), empty_map())
