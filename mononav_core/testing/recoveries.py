"""Contract suite for recoveries: what every :class:`~mononav_core.interfaces.Recovery` promises.

Use it from a plugin's tests::

    from mononav_core.testing.recoveries import RecoveryContract

    class TestMyRecovery(RecoveryContract):
        @pytest.fixture
        def make_recovery(self):
            return lambda seed=0: MyRecovery(MyRecovery.Params(), Context(seed=seed))

The promises (docs/plugins.md, "The path rule for recoveries"):

- an answer is None or a :class:`~mononav_core.types.Plan` whose every setpoint passes the
  loop's own check (``mononav_core.guards.validate_setpoint``) against the ``setpoint_limits`` of
  the request: the vehicle's defaults and a tight set (:attr:`RecoveryContract.tight_limits`);
- the path rule: ``path_world_m`` starts at the state and is what the setpoints fly (the flight,
  integrated finely, stays within :attr:`~RecoveryContract.path_tolerance_m` of the path and ends
  at its last flown point), and the core's check accepts it: densified, it keeps min(the
  planner's clearance, the clearance where it starts) from the map;
- it gives up: within one blocked spell (the state moved to where each plan ends, ``attempt``
  counting up) it answers None after at most :attr:`~RecoveryContract.max_attempts_per_spell`
  plans, each at most :attr:`~RecoveryContract.max_plan_duration_s` long;
- it applies somewhere (one of the scenes gets a plan), the same request and seed give the same
  answer, unknown params are refused, and ``requires`` is a set of names that assembly checks.

Scenes (:meth:`RecoveryContract.scenes`) are exact analytic maps
(:class:`~mononav_core.testing.fakes.PointSetMap`) with the vehicle blocked in a hallway, beside a
side opening, or inside the clearance margin; override ``scenes`` to add your own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Optional, Sequence

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial import cKDTree

from ..guards import SetpointRejected, validate_setpoint
from ..interfaces import Recovery, RecoveryRequest, SetpointLimits
from ..types import Plan, Setpoint, Stop, StopCode, VehicleState
from .fakes import PointSetMap, wall_points
from .planners import state_at

__all__ = ["Scene", "RecoveryContract", "flown_positions", "PLANNER_STOPS"]

#: Every stop code a recovery may be asked about (the planner's answers and the monitor's stop).
PLANNER_STOPS = (StopCode.NO_VALID_PATH, StopCode.START_OCCUPIED, StopCode.GOAL_OCCUPIED, StopCode.GOAL_UNSEEN,
                 StopCode.NO_PROGRESS, StopCode.TIMEOUT, StopCode.UNKNOWN, StopCode.COLLISION_MONITOR)


@dataclass(frozen=True)
class Scene:
    """One blocked situation: the map, the state, the flown path (oldest first) and the stop."""

    name: str
    map: PointSetMap
    state: VehicleState
    flown_world_m: np.ndarray
    stop: Stop
    goal_world_m: Optional[np.ndarray] = None


def flown_positions(state: VehicleState, setpoints: Sequence[Setpoint], spacing_m: float = 0.005) -> tuple[np.ndarray, float]:
    """Positions the setpoints fly from ``state`` (constant body velocity and yaw rate each; the
    height moves linearly to each setpoint's height over its duration), sampled at most
    ``spacing_m`` apart and at least 16 times per setpoint (midpoint heading: O(h^2)); the final yaw."""
    p = np.array(state.position_m, dtype=np.float64)
    psi = float(state.yaw_rad)
    out = [p[None].copy()]
    for sp in setpoints:
        length = math.hypot(sp.vx_m_s, sp.vy_m_s) * sp.duration_s + abs(sp.height_m - p[2])
        n = max(16, int(math.ceil(length / spacing_m)))
        h = sp.duration_s / n
        k = np.arange(1, n + 1)
        mid = psi + sp.yaw_rate_rad_s * h * (k - 0.5)  # the heading at the middle of each substep
        step = np.empty((n, 3))
        step[:, 0] = np.cumsum(h * (sp.vx_m_s * np.cos(mid) - sp.vy_m_s * np.sin(mid)))
        step[:, 1] = np.cumsum(h * (sp.vx_m_s * np.sin(mid) + sp.vy_m_s * np.cos(mid)))
        step[:, 2] = (sp.height_m - p[2]) * k / n
        out.append(p + step)
        p = out[-1][-1].copy()
        psi += sp.yaw_rate_rad_s * sp.duration_s
    return np.concatenate(out), psi


def _densified(points: np.ndarray, spacing_m: float) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing_m)))
        out.append(a + (np.arange(1, n + 1)[:, None] / n) * (b - a))
    return np.concatenate(out)


class RecoveryContract:
    """Base test class: subclass it and provide the ``make_recovery`` fixture (``seed -> Recovery``)."""

    #: Flight height of every scene (m).
    height_m = 0.4
    #: The planner's clearance c the requests carry (``min_clearance_m``).
    required_clearance_m = 0.5
    #: A tight vehicle: every answer must fit these too (a long move is several short setpoints).
    tight_limits = SetpointLimits(max_speed_m_s=0.1, max_yaw_rate_rad_s=0.3, min_height_m=0.1, max_height_m=3.0,
                                  max_duration_s=0.25)
    #: The flight may stray this far from the path (m): the path is what the setpoints fly.
    path_tolerance_m = 0.01
    #: A recovery answers None after at most this many plans in one blocked spell.
    max_attempts_per_spell = 20
    #: The longest plan one attempt may fly (s).
    max_plan_duration_s = 60.0

    @pytest.fixture
    def make_recovery(self) -> Callable[..., Recovery[Any]]:
        raise NotImplementedError("a RecoveryContract subclass must provide the make_recovery fixture")

    # -- scenes -------------------------------------------------------------------------------
    def hallway_flown(self, end_xy: tuple[float, float] = (0.0, 0.0), length_m: float = 2.0) -> np.ndarray:
        """A straight flown path along +x ending at ``end_xy``."""
        x = np.linspace(end_xy[0] - length_m, end_xy[0], 41)
        return np.stack([x, np.full_like(x, end_xy[1]), np.full_like(x, self.height_m)], axis=1)

    def scenes(self) -> list[Scene]:
        z = self.height_m
        goal = np.array([10.0, 0.0, z])
        blocked = np.concatenate([wall_points((-4.0, s * 0.8), (1.0, s * 0.8)) for s in (-1, 1)]
                                 + [wall_points((0.55, -0.8), (0.55, 0.8))])
        side = np.concatenate([wall_points((-3.0, -0.8), (1.0, -0.8)), wall_points((-3.0, 0.8), (-0.3, 0.8)),
                               wall_points((1.0, -0.8), (1.0, 0.8))])
        corridor = np.concatenate([wall_points((-4.0, s * 0.8), (8.0, s * 0.8)) for s in (-1, 1)])
        start = state_at(0.0, 0.0, z)
        return [
            Scene("blocked-hallway", PointSetMap(blocked), start, self.hallway_flown(),
                  Stop("no feasible candidate", StopCode.NO_VALID_PATH), goal),
            Scene("side-opening", PointSetMap(side), start, self.hallway_flown(),
                  Stop("no feasible candidate", StopCode.NO_VALID_PATH), goal),
            Scene("monitor-stop", PointSetMap(blocked), start, self.hallway_flown(),
                  Stop("the collision monitor stopped a setpoint", StopCode.COLLISION_MONITOR), goal),
            Scene("inside-margin", PointSetMap(corridor), state_at(0.0, 0.45, z, 0.6), self.hallway_flown((0.0, 0.45)),
                  Stop("the start is within the margin", StopCode.START_OCCUPIED), goal),
            Scene("no-goal", PointSetMap(blocked), start, self.hallway_flown(),
                  Stop("no feasible candidate", StopCode.NO_VALID_PATH), None),
        ]

    def request(self, scene: Scene, attempt: int = 0, tried: tuple[Any, ...] = (), limits: Optional[SetpointLimits] = None,
                state: Optional[VehicleState] = None, flown: Optional[np.ndarray] = None) -> RecoveryRequest:
        return RecoveryRequest(state=scene.state if state is None else state, goal_world_m=scene.goal_world_m,
                               map=scene.map, stop=scene.stop,
                               flown_path_world_m=scene.flown_world_m if flown is None else flown,
                               attempt=attempt, tried=tried, min_clearance_m=self.required_clearance_m,
                               setpoint_limits=SetpointLimits() if limits is None else limits)

    def answers(self, make_recovery: Callable[..., Recovery[Any]], limits: Optional[SetpointLimits] = None
                ) -> list[tuple[Scene, RecoveryRequest, Optional[Plan]]]:
        """(scene, request, answer) for every scene and every stop code, first attempts."""
        out: list[tuple[Scene, RecoveryRequest, Optional[Plan]]] = []
        for scene in self.scenes():
            for code in dict.fromkeys((scene.stop.code, *PLANNER_STOPS)):
                s = scene if code is scene.stop.code else replace(scene, stop=Stop(f"stopped: {code.value}", code))
                req = self.request(s, limits=limits)
                out.append((s, req, make_recovery(0).attempt(req)))
        return out

    # -- checks -------------------------------------------------------------------------------
    def assert_keeps_the_promises(self, plan: Optional[Plan], request: RecoveryRequest, where: str) -> None:
        """None, or a plan within the limits that keeps the path rule (see the module docstring)."""
        if plan is None:
            return
        assert isinstance(plan, Plan), f"{where}: expected a Plan or None, got {type(plan).__name__}"
        assert plan.setpoints, f"{where}: a Plan without setpoints"
        for i, sp in enumerate(plan.setpoints):
            try:
                validate_setpoint(sp, request.setpoint_limits, clamp=False)
            except SetpointRejected as exc:
                raise AssertionError(f"{where}: setpoint {i} {sp} is refused by the loop: {exc}") from None
        assert plan.duration_s <= self.max_plan_duration_s, f"{where}: a plan of {plan.duration_s:.1f} s"
        state = request.state
        path = np.asarray(plan.path_world_m, dtype=np.float64)
        assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 1 and np.all(np.isfinite(path)), (
            f"{where}: path_world_m must be finite (N, 3), got shape {path.shape}")
        np.testing.assert_allclose(path[0], state.position_m, atol=1e-9,
                                   err_msg=f"{where}: the path must start at the state")
        n = plan.flown_points if plan.flown_points and plan.flown_points > 0 else len(path)
        assert 1 <= n <= len(path), f"{where}: flown_points {plan.flown_points} for a path of {len(path)}"
        # What it flies is what is checked: the flight stays on the path and ends at its flown end.
        flight, _ = flown_positions(state, plan.setpoints)
        checked = _densified(path[:n], 0.25 * self.path_tolerance_m)
        off, _ = cKDTree(checked).query(flight)
        worst = int(np.argmax(off))
        assert off[worst] <= self.path_tolerance_m, (
            f"{where}: the setpoints fly {off[worst]:.3f} m off path_world_m (at {flight[worst].round(3).tolist()})")
        assert np.linalg.norm(flight[-1] - path[n - 1]) <= self.path_tolerance_m, (
            f"{where}: the flight ends at {flight[-1].round(3).tolist()}, the path at {path[n - 1].round(3).tolist()}")
        # The core's rule: densified, the path keeps min(c, clearance here).
        here = float(np.asarray(request.map.clearance(np.asarray(state.position_m, float)[None]))[0])
        floor = min(request.min_clearance_m, here)
        dense = _densified(path, 0.5 * float(request.map.voxel_size_m))
        low = float(np.min(request.map.clearance(dense)))
        assert low >= floor - 1e-9, f"{where}: the path comes within {low:.3f} m of an obstacle (floor {floor:.3f} m)"

    # -- the contract ---------------------------------------------------------------------------
    def test_params_refuse_unknown_keys(self, make_recovery: Callable[..., Recovery[Any]]) -> None:
        with pytest.raises(ValidationError):
            type(make_recovery(0)).Params(not_a_key_of_any_recovery=1)

    def test_requires_is_a_set_of_names_checked_at_assembly(self, make_recovery: Callable[..., Recovery[Any]]) -> None:
        from ..episode.recovery import recovery_problems

        recovery = make_recovery(0)
        requires = type(recovery).requires
        assert isinstance(requires, frozenset) and all(isinstance(r, str) and r for r in requires), requires

        class Bare:
            provides: frozenset[str] = frozenset()

        class Providing:
            provides = frozenset(requires)

        problems = recovery_problems([("recoveries[0]", "it", recovery)], {"vehicle": Bare, "map": Bare})
        assert bool(problems) == bool(requires), problems
        if requires:
            assert len(problems) == 1 and all(repr(r) in problems[0] for r in requires), problems
        assert recovery_problems([("recoveries[0]", "it", recovery)], {"vehicle": Bare, "map": Providing}) == []

    def test_it_applies_somewhere(self, make_recovery: Callable[..., Recovery[Any]]) -> None:
        answered = [(s.name, s.stop.code.value) for s, _, plan in self.answers(make_recovery) if plan is not None]
        assert answered, "no scene and no stop code got a plan: the recovery never applies"

    @pytest.mark.parametrize("limits", ["vehicle-defaults", "tight"])
    def test_answers_keep_the_limits_and_the_path_rule(self, make_recovery: Callable[..., Recovery[Any]], limits: str) -> None:
        chosen = SetpointLimits() if limits == "vehicle-defaults" else self.tight_limits
        for scene, req, plan in self.answers(make_recovery, chosen):
            self.assert_keeps_the_promises(plan, req, f"{scene.name} [{scene.stop.code.value}]")

    @pytest.mark.parametrize("limits", ["vehicle-defaults", "tight"])
    def test_gives_up_within_a_blocked_spell(self, make_recovery: Callable[..., Recovery[Any]], limits: str) -> None:
        """Attempt after attempt, flying each plan to its end, the answer becomes None."""
        chosen = SetpointLimits() if limits == "vehicle-defaults" else self.tight_limits
        for scene in self.scenes():
            recovery = make_recovery(0)
            tried: tuple[str, ...]
            state, flown, tried = scene.state, np.asarray(scene.flown_world_m, dtype=np.float64), ()
            for attempt in range(self.max_attempts_per_spell + 1):
                req = self.request(scene, attempt=attempt, tried=tried, limits=chosen, state=state, flown=flown)
                plan = recovery.attempt(req)
                where = f"{scene.name} attempt {attempt}"
                if plan is None:
                    break
                self.assert_keeps_the_promises(plan, req, where)
                flight, yaw = flown_positions(state, plan.setpoints, spacing_m=0.05)
                state = state_at(*flight[-1], yaw)  # type: ignore[call-arg]  # mypy cannot count a starred array (3 items)
                flown = np.concatenate([flown, flight[1:]])
                tried = (*tried, "it")
            else:
                pytest.fail(f"{scene.name}: still answering after {self.max_attempts_per_spell} plans in one spell")

    def test_same_request_same_answer(self, make_recovery: Callable[..., Recovery[Any]]) -> None:
        for scene in self.scenes():
            a = make_recovery(3).attempt(self.request(scene))
            b = make_recovery(3).attempt(self.request(scene))
            assert type(a) is type(b), scene.name
            if isinstance(a, Plan) and isinstance(b, Plan):  # (the same type, asserted above)
                assert a.setpoints == b.setpoints, scene.name
                np.testing.assert_array_equal(a.path_world_m, b.path_world_m)
