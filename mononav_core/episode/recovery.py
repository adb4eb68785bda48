"""The recovery policy: which recovery flies after a planner or collision-monitor stop.

Inputs are explicit: the ``run:`` settings, the components (map, planner, recoveries, names),
the stage timer, the vehicle clock and a callback that announces an accepted recovery plan (the
loop fires ``mononav_plan_computed`` with it). One rule holds for every recovery, whoever wrote
it: its path, densified, never comes closer to an occupied cell than min(the planner's required
clearance, the clearance where it starts) (docs/plugins.md, "The path rule for recoveries").
Assembly refuses recoveries whose ``requires`` no component provides (:func:`recovery_problems`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from ..errors import PluginFailure, plugin_call
from ..interfaces import RecoveryRequest
from ..outcomes import Outcome
from ..summary import rounded
from ..types import Plan, Stop, StopCode, VehicleState
from .records import EpisodeEnd
from .timer import StageTimer

if TYPE_CHECKING:
    from ..assembly import Components
    from ..config import RunSettings
    from ..interfaces import Recovery

__all__ = ["BlockedSpell", "RecoveryPolicy", "densified", "path_keeps_clearance", "recovery_problems"]

log = logging.getLogger(__name__)  # the run's story at --log-level info (mononav_core/episode/story.py)

# Who may provide what a recovery requires, in the order the refusal names them.
_PROVIDERS = ("vehicle", "map", "planner", "depth")


def recovery_problems(recoveries: Sequence[tuple[str, str, Any]], components: dict[str, Any],
                      names: Optional[dict[str, str]] = None) -> list[str]:
    """Reasons why configured recoveries cannot run with the selected components: each
    recovery's ``requires`` must be provided by the vehicle, the map, the planner or the depth
    estimator (their ``provides``; classes or built instances). ``recoveries``: (label, name,
    class or instance) with label e.g. ``recoveries[0]``; ``components``: section -> class or
    instance; ``names``: section -> plugin name, for the message. One line per recovery."""
    names = names or {}
    provided: set[str] = set()
    for section in _PROVIDERS:
        if section in components:
            provided |= set(getattr(components[section], "provides", frozenset()))
    problems = []
    for label, name, recovery in recoveries:
        missing = sorted(set(getattr(recovery, "requires", frozenset())) - provided)
        if missing:
            who = ", ".join(f"the {s} ({names[s]})" if s in names else f"the {s}" for s in _PROVIDERS if s in components)
            problems.append(f"{label} ({name}): recovery requires {', '.join(repr(m) for m in missing)}, "
                            f"which none of {who} provides")
    return problems


def densified(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """The polyline through ``points`` sampled at most ``spacing_m`` apart (a sparse path must not
    step over a wall between its vertices)."""
    if len(points) < 2 or spacing_m <= 0:
        return points
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing_m)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def path_keeps_clearance(components: Components, plan: Plan | Stop, floor_m: Optional[float] = None) -> bool:
    """Whether every point of ``plan.path_world_m`` keeps ``floor_m`` (default: the planner's
    required clearance) from the map's occupied cells (a Stop, or a plan without a path: True)."""
    if not isinstance(plan, Plan):
        return True
    points = densified(np.asarray(plan.path_world_m, dtype=float).reshape(-1, 3),
                       0.5 * float(components.map.voxel_size_m))
    if not len(points):
        return True
    need = float(components.planner.required_clearance_m) if floor_m is None else floor_m
    with plugin_call("map", components.names.get("map", "map")):
        clearance = np.asarray(components.map.clearance(points), dtype=float)
    return bool(np.all(clearance >= need - 1e-9))


@dataclass
class BlockedSpell:
    """Recoveries tried since the planner last got the vehicle moving."""

    origin_world_m: np.ndarray
    goal_distance_m: Optional[float] = None  # distance to the goal where the spell began
    attempts: dict[str, Any] = field(default_factory=dict)
    tried: list[Any] = field(default_factory=list)
    monitor_replans: int = 0  # collision-monitor stops of this spell that got a fresh plan


class RecoveryPolicy:
    """Blocked spells and the recoveries flown in them (``counts``, ``log`` go to the summary)."""

    def __init__(self, settings: RunSettings, components: Components, timer: StageTimer, clock: Callable[[], float],
                 announce: Callable[[VehicleState, Plan], None]) -> None:
        self.settings, self.components, self.timer = settings, components, timer
        self.clock, self.announce = clock, announce
        self.spell: Optional[BlockedSpell] = None
        self.counts: dict[str, int] = {}
        self.log: list[dict[str, Any]] = []

    @property
    def last_tried(self) -> str:
        """The recovery flown last in this spell ("?" when none)."""
        return self.spell.tried[-1] if self.spell is not None and self.spell.tried else "?"

    def begin_spell(self, state: VehicleState, goal_world_m: Optional[np.ndarray]) -> BlockedSpell:
        if self.spell is None:
            goal_distance = None if goal_world_m is None else float(np.linalg.norm(state.position_m - goal_world_m))
            self.spell = BlockedSpell(np.array(state.position_m, dtype=float), goal_distance)
        return self.spell

    def end_spell_if_moved(self, state: VehicleState, goal_world_m: Optional[np.ndarray]) -> None:
        """A blocked spell ends once planner plans have made progress: with a goal, the vehicle is
        ``recovery_reset_distance_m`` closer to it than where the spell began (wandering toward
        frontiers and back, as in a dead end, does not reset the recoveries' attempts); without
        one, that far from where the spell began."""
        spell = self.spell
        if spell is None:
            return
        reset = self.settings.recovery_reset_distance_m
        if spell.goal_distance_m is not None and goal_world_m is not None:
            progressed = spell.goal_distance_m - float(np.linalg.norm(state.position_m - goal_world_m)) >= reset
        else:
            progressed = float(np.linalg.norm(state.position_m - spell.origin_world_m)) >= reset
        if progressed:
            if spell.tried:
                log.info("t=%.2f s recoveries worked: the planner got the vehicle moving again after %s", self.clock(),
                         ", ".join(f"{n} x{spell.tried.count(n)}" for n in dict.fromkeys(spell.tried)))
            self.spell = None

    def recover(self, stop: Stop, state: VehicleState, goal_world_m: Optional[np.ndarray], flown_path_world_m: np.ndarray) -> Plan:
        """A recovery's plan after ``stop``, or :class:`EpisodeEnd` (none configured, none helps,
        or the run's limit of recoveries reached)."""
        who = "monitor stop" if stop.code is StopCode.COLLISION_MONITOR else "planner stop"
        if not self.components.recoveries:
            raise EpisodeEnd(Outcome.STOPPED, f"{who}: {stop.reason}", stop.code)
        spell = self.begin_spell(state, goal_world_m)
        total = sum(self.counts.values())
        if total < self.settings.max_recoveries:
            for name, recovery in self.components.recoveries:
                plan = self._attempt(name, recovery, stop, state, goal_world_m, flown_path_world_m, spell)
                if plan is not None:
                    return plan
        tried = ", ".join(f"{n} x{spell.tried.count(n)}" for n in dict.fromkeys(spell.tried)) or "none applied"
        limit = self.settings.max_recoveries
        capped = f" (limit of {limit} recoveries per run reached)" if total >= limit else ""
        log.info("t=%.2f s no recovery helps after the %s [%s]; tried: %s%s", self.clock(), who, stop.code.value, tried, capped)
        raise EpisodeEnd(Outcome.STOPPED, f"{who}: {stop.reason}; recoveries tried: {tried}{capped}",
                         StopCode.RECOVERIES_EXHAUSTED)

    def _attempt(self, name: str, recovery: Recovery[Any], stop: Stop, state: VehicleState,
                 goal_world_m: Optional[np.ndarray], flown: np.ndarray, spell: BlockedSpell) -> Optional[Plan]:
        """One recovery's answer, held to the path rule; None when it does not apply or is refused."""
        components = self.components
        request = RecoveryRequest(
            state=state, goal_world_m=goal_world_m, map=components.map, stop=stop,
            flown_path_world_m=flown, attempt=spell.attempts.get(name, 0), tried=tuple(spell.tried),
            min_clearance_m=float(components.planner.required_clearance_m),
            setpoint_limits=components.vehicle.setpoint_limits,
        )
        t0 = time.perf_counter()
        with plugin_call("recovery", name):
            plan = recovery.attempt(request)
        self.timer.add({"recovery_ms": (time.perf_counter() - t0) * 1e3})
        if plan is None:
            log.debug("t=%.2f s recovery %s does not apply (attempt %d)", self.clock(), name, request.attempt + 1)
            return None
        if not isinstance(plan, Plan) or not plan.setpoints:
            raise PluginFailure(f"recovery plugin {name!r} returned {type(plan).__name__}; expected a Plan with setpoints or None")
        with plugin_call("map", components.names.get("map", "map")):
            here = float(np.asarray(components.map.clearance(np.asarray(state.position_m, float)[None, :]))[0])
        floor = min(float(components.planner.required_clearance_m), here)
        if not path_keeps_clearance(components, plan, floor):
            self.log.append({"recovery": name, "stop_code": stop.code.value, "rejected":
                             f"its path comes closer than {floor:.3f} m to an occupied cell",
                             "time_s": rounded(self.clock())})
            log.info("t=%.2f s recovery %s refused: %s", self.clock(), name, self.log[-1]["rejected"])
            return None
        spell.attempts[name] = spell.attempts.get(name, 0) + 1
        spell.tried.append(name)
        self.counts[name] = self.counts.get(name, 0) + 1
        self.log.append({"recovery": name, "stop_code": stop.code.value, "time_s": rounded(self.clock())})
        log.info("t=%.2f s recovery %s (attempt %d, %d of at most %d this run) after the %s [%s]: %d setpoints over %.2f s",
                 self.clock(), name, spell.attempts[name], sum(self.counts.values()), self.settings.max_recoveries,
                 "monitor stop" if stop.code is StopCode.COLLISION_MONITOR else "planner stop", stop.code.value,
                 len(plan.setpoints), plan.duration_s)
        self.announce(state, plan)
        return plan
