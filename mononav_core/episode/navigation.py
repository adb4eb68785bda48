"""The live step cycle: observe, plan (or recover), fly one setpoint, again, until an ending.

:class:`LiveNavigation` drives a :class:`~mononav_core.loop.Run` through the run's public step
operations (``observe``, ``plan``, ``fly``, ``hold``) and its recovery policy; a playback run has
its own cycle (:class:`mononav_core.playback.PlaybackNavigation`) over the same operations.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Optional, Protocol, TYPE_CHECKING


from ..collision_monitor import MonitorDecision
from ..outcomes import Outcome
from ..types import Setpoint, Stop, StopCode, VehicleState
from .records import EpisodeEnd, MonitorStop

if TYPE_CHECKING:
    from ..loop import Run

__all__ = ["Navigation", "LiveNavigation", "HOLD_STEP_S"]

HOLD_STEP_S = 0.1  # how long one hold setpoint lasts while the vehicle is not autonomous


class Navigation(Protocol):
    """What a run's step cycle offers (:class:`LiveNavigation`, ``playback.PlaybackNavigation``)."""

    def navigate(self, run: "Run") -> None: ...


class LiveNavigation:
    """The loop of a live (or simulated) episode; ends by raising EpisodeEnd (or a failure)."""

    def __init__(self) -> None:
        self._monitor_stop: Optional[Stop] = None  # a monitor stop waiting for the recoveries

    def navigate(self, run: "Run") -> None:
        settings, vehicle = run.config.run, run.components.vehicle
        pending: deque[Any] = deque()
        phase = "flight"
        warm_left = settings.warm_start_plans
        plan_started_s = run.start_time_s
        assert plan_started_s is not None  # Run.execute sets it before navigating
        while True:
            state = run.observe()
            now = vehicle.clock_s()
            if not vehicle.autonomous:
                # Manual control: keep mapping, hold position; plan afresh once autonomy starts.
                pending.clear()
                run.fly(Setpoint(0.0, 0.0, 0.0, state.height_m, HOLD_STEP_S), state, "hold")
                continue
            period_over = (settings.replan_period_s is not None and phase == "flight"
                           and now - plan_started_s >= settings.replan_period_s)
            if self._monitor_stop is not None:
                # The monitor stopped and the vehicle hovered: the recoveries take over, as after a planner Stop.
                stop, self._monitor_stop = self._monitor_stop, None
                pending, phase, plan_started_s = deque(run.recover(stop, state).setpoints), "recovery", now
            elif not pending or period_over:
                pending, phase, warm_left = self._replan(run, state, phase, warm_left)
                plan_started_s = now
            try:
                run.fly(pending.popleft(), state, phase)
            except MonitorStop as stop:
                pending.clear()
                warm_left = 0  # no more blind straight plans once the monitor has stopped one
                self._hover_after_monitor_stop(run, stop.decision, state)
                continue
            if not pending:
                phase = "flight"

    @staticmethod
    def _replan(run: "Run", state: VehicleState, phase: str, warm_left: int) -> tuple[deque[Setpoint], str, int]:
        """(setpoints to fly, their phase, warm-start plans left) from the planner or, after its Stop, a recovery."""
        limit = run.config.run.max_replans
        if phase == "flight":
            run.recovery.end_spell_if_moved(state, run.goal_world_m)
        if limit is not None and run.replans >= limit:
            raise EpisodeEnd(Outcome.TIMEOUT, f"replan limit of {limit} reached", StopCode.TIMEOUT)
        result = run.plan(state, warm_left)
        warm_left = 0 if run.warm_start_cut_at is not None else max(0, warm_left - 1)
        if isinstance(result, Stop):
            return deque(run.recover(result, state).setpoints), "recovery", warm_left
        return deque(result.setpoints), "flight", warm_left

    def _hover_after_monitor_stop(self, run: "Run", decision: MonitorDecision, state: VehicleState) -> None:
        """Hover (recorded with the stop's decision), dropping the rest of the plan. The first
        ``fresh_plans`` monitor stops of a blocked spell get the planner a fresh plan on the newest
        map (the stopped plan may predate the frames that show the obstacle); any later one in the
        spell goes to the recoveries (code ``collision_monitor``). A spell ends as after a planner stop:
        once planner plans have brought the vehicle ``recovery_reset_distance_m`` closer to the goal."""
        settings = run.config.run.collision_monitor
        hover_s = min(settings.hover_s, float(run.components.vehicle.setpoint_limits.max_duration_s))
        hold = Setpoint(0.0, 0.0, 0.0, float(decision.setpoint.height_m), hover_s)
        replans = run.recovery.spell.monitor_replans if run.recovery.spell is not None else 0
        told = replans >= settings.fresh_plans
        run.story.monitor_stop(run, state.time_s, decision, "the recoveries" if told else "a fresh plan on the newest map")
        run.fly(hold, state, "monitor", noted=decision)
        spell = run.recovery.begin_spell(state, run.goal_world_m)
        if told:
            self._monitor_stop = Stop(decision.reason, StopCode.COLLISION_MONITOR)
        else:
            spell.monitor_replans += 1
