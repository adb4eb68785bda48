"""The navigation loop: sense, retarget, estimate depth, integrate, replan (or recover), act.

The same code serves simulated vehicles (simulated clock, deterministic for a seed) and real
ones (wall clock): it only ever calls the Vehicle interface. Hooks fire at each stage (see
hooks.py); the run recorder is one of them. Assembly (building the components) lives in
:mod:`mononav_core.assembly`; the typed result in :mod:`mononav_core.summary`.

Safety lives here, so that no plugin can forget it (see docs/reliability.md):
- every setpoint is validated before it reaches the vehicle (:mod:`mononav_core.guards`);
- watchdogs stop a blind flight (no valid depth, no frames) and a frozen vehicle clock;
- the collision monitor checks every setpoint, whoever commanded it, against the newest depth
  frames and the map before it is flown, and slows it or stops (:mod:`mononav_core.collision_monitor`);
- any failure, signal or plugin ``sys.exit`` ends hovering, then landed, with everything saved;
  the safe ending itself is shielded from further signals.
"""

from __future__ import annotations

import inspect
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from .assembly import Components, build_components, check_compatibility
from .collision_monitor import STOP, CollisionMonitor, MonitorDecision
from .config import RunConfig
from .errors import ConfigError, MonoNavError, PluginFailure, plugin_call
from .guards import BlindFlightWatch, FrozenClockWatch, SetpointRejected, depth_quality, validate_setpoint
from .interfaces import RecoveryRequest
from .metrics import progress_to_goal
from .outcomes import Outcome
from .pipeline import FramePipeline
from .pipelined_perception import DepthWorker
from .signals import NO_GUARD, RunInterrupted
from .summary import Landing, RunSummary, rounded, vector
from .types import Deadline, Plan, Setpoint, StepEvents, Stop, StopCode, VehicleState

__all__ = ["Run", "StepRecord", "StageTimer", "OUTCOMES", "Components", "build_components", "check_compatibility"]

OUTCOMES = tuple(o.value for o in Outcome)
HOLD_STEP_S = 0.1  # how long one hold setpoint lasts while the vehicle is not autonomous


@dataclass(frozen=True)
class StepRecord:
    """One flown setpoint (``phase`` "flight", "recovery" or "hold"), or the safe ending's
    "hover" / "land" (then ``setpoint`` is the hold that was commanded and ``step`` the last
    flown step's number)."""

    step: int
    time_s: float
    state: VehicleState
    true_state: Optional[VehicleState]
    setpoint: Setpoint
    replan: int
    events: StepEvents
    phase: str = "flight"
    monitor: Optional[MonitorDecision] = None  # the collision monitor's intervention (None: none)


@dataclass
class StageTimer:
    totals_ms: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    samples_ms: dict = field(default_factory=dict)

    def add(self, timings_ms: dict) -> None:
        for k, v in timings_ms.items():
            self.totals_ms[k] = self.totals_ms.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1
            if k == "plan_ms":
                self.samples_ms.setdefault(k, []).append(v)

    def means(self) -> dict:
        return {k: round(self.totals_ms[k] / self.counts[k], 3) for k in sorted(self.totals_ms)}

    def median(self, key: str) -> Optional[float]:
        values = self.samples_ms.get(key)
        return round(statistics.median(values), 3) if values else None


def _densified(points: np.ndarray, spacing_m: float) -> np.ndarray:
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


class _MonitorStop(Exception):
    """The collision monitor stopped a setpoint: the loop hovers, then replans or asks the recoveries."""

    def __init__(self, decision: MonitorDecision):
        super().__init__(decision.reason)
        self.decision = decision


class _EpisodeEnd(Exception):
    """Raised inside the loop's helpers to end the episode with an outcome (not an error)."""

    def __init__(self, outcome: Outcome, reason: str, code: Optional[StopCode] = None, collision_point=None):
        super().__init__(reason)
        self.outcome, self.reason, self.code, self.collision_point = outcome, reason, code, collision_point


@dataclass
class _BlockedSpell:
    """Recoveries tried since the planner last got the vehicle moving."""

    origin_world_m: np.ndarray
    goal_distance_m: Optional[float] = None  # distance to the goal where the spell began
    attempts: dict = field(default_factory=dict)
    tried: list = field(default_factory=list)
    monitor_replanned: bool = False  # a collision-monitor stop of this spell already got a fresh plan


class Run:
    """One navigation episode. Passed to every hook as ``run``.

    Attributes hooks may read: ``config``, ``components`` (vehicle, depth, map, planner,
    recoveries), ``pipeline``, ``output_dir``, ``goal_world_m``, ``path_estimated`` /
    ``path_true`` (lists of positions), ``replans``, ``steps``, ``result`` (the typed
    :class:`RunSummary`, after the end) and ``summary`` (its dict, as written to summary.json).
    """

    def __init__(self, config: RunConfig, components: Components, plugin_manager, output_dir: Optional[Path] = None,
                 ground_truth_views: bool = False, signals=None):
        self.config = config
        self.components = components
        self.plugin_manager = plugin_manager
        self.hook = plugin_manager.hook
        self.output_dir = output_dir
        self.signals = signals if signals is not None else NO_GUARD
        try:
            self.pipeline = FramePipeline(
                components.vehicle.camera, components.depth, components.map, config.retarget,
                ground_truth_views=ground_truth_views, names=components.names,
            )
        except ConfigError as exc:  # e.g. views that see nothing of the camera: name the config file
            raise ConfigError(f"{config.source}: {exc}") from None
        settings = config.run
        self.goal_world_m: Optional[np.ndarray] = None
        self.path_estimated: list[np.ndarray] = []
        self.path_true: list[np.ndarray] = []
        self.timer = StageTimer()
        self.replans = 0
        self.steps = 0
        self.summary: dict = {}
        self.result: Optional[RunSummary] = None
        self.last_result = None
        self.recovery_counts: dict[str, int] = {}
        self.recovery_log: list[dict] = []
        self.setpoints_clamped = 0
        self.warm_start_cut_at: Optional[int] = None  # the replan whose straight warm-start plan was not clear
        self.hook_errors: list[str] = []
        self._stop_request: Optional[str] = None
        self._spell: Optional[_BlockedSpell] = None
        self._last_state: Optional[VehicleState] = None
        self.current_frame_index: Optional[int] = None  # the newest frame observed (hooks may read it)
        self._blind = BlindFlightWatch(settings.blind_frames_max, settings.blind_valid_fraction,
                                       None if components.vehicle.commands_ignored else settings.frame_timeout_s)
        self._clock = FrozenClockWatch(settings.frozen_clock_steps)
        self._planner_takes_deadline = "deadline" in inspect.signature(components.planner.plan).parameters
        # Depth on a worker thread (run.pipelined_depth): a real-time vehicle keeps being commanded
        # while a slow estimate runs; simulated and playback runs stay sequential (deterministic).
        mode, vehicle = settings.pipelined_depth, components.vehicle
        realtime = not vehicle.is_simulated and not vehicle.commands_ignored
        self.depth_worker: Optional[DepthWorker] = (
            DepthWorker(self.pipeline, settings.frame_timeout_s) if mode == "on" or (mode == "auto" and realtime) else None)
        if self.depth_worker is not None:
            self._blind.frame_source = "fresh fused depth"  # the watch then measures the fused depth's age
        self.fused_frame_index: Optional[int] = None  # the frame the newest fusion used (hooks may read it)
        self.monitor = self._make_monitor()
        self._monitor_stop: Optional[Stop] = None  # a monitor stop waiting for the recoveries

    def _make_monitor(self) -> CollisionMonitor:
        settings, vehicle = self.config.run.collision_monitor, self.components.vehicle
        monitor = CollisionMonitor(settings, np.asarray(vehicle.T_body_camera, dtype=float),
                                   max_duration_s=float(vehicle.setpoint_limits.max_duration_s))
        if not settings.enabled:
            monitor.active, monitor.off_reason = False, "run.collision_monitor.enabled: false"
        elif vehicle.commands_ignored:
            monitor.active, monitor.off_reason = False, "the vehicle ignores commands (playback)"
        return monitor

    def _map_clearance(self, points_world_m: np.ndarray) -> np.ndarray:
        with plugin_call("map", self.components.names.get("map", "map"), self.current_frame_index):
            return self.components.map.clearance(points_world_m)

    def request_stop(self, reason: str) -> None:
        """Ask the loop to end the episode at the next check (outcome 'stopped'); for hooks
        such as an evaluator that has seen enough frames."""
        self._stop_request = str(reason)

    # -- hooks -------------------------------------------------------------------------------
    def _call_hook(self, name: str, frame: Optional[int] = None, collect: bool = False, **kwargs) -> None:
        """Call every implementation of hook ``name`` one by one, so that a failure names its
        plugin; with ``collect`` a failure is recorded and the others still run (run end)."""
        caller = getattr(self.hook, name)
        impls = caller.get_hookimpls()
        if any(getattr(i, "hookwrapper", False) or getattr(i, "wrapper", False) for i in impls):
            with plugin_call("hook", "(hook wrappers)", frame, what=name):
                caller(**kwargs)
            return
        for impl in reversed(impls):  # pluggy's own calling order
            try:
                with plugin_call("hook", impl.plugin_name, frame, what=name):
                    impl.function(*(kwargs[a] for a in impl.argnames))
            except PluginFailure as exc:
                if not collect:
                    raise
                self.hook_errors.append(str(exc))

    # -- helpers -----------------------------------------------------------------------------
    def _resolve_goal(self) -> Optional[np.ndarray]:
        goal = self.config.run.goal_m
        vehicle = self.components.vehicle
        if goal == "vehicle":
            g = vehicle.default_goal_world_m
            return None if g is None else np.asarray(g, dtype=np.float64)
        if goal is None:
            return None
        g = np.asarray(goal, dtype=np.float64)
        try:
            vehicle.validate_goal(g)
        except ValueError as exc:
            raise ConfigError(f"{self.config.source}: run.goal_m: {exc}") from None
        return g

    @property
    def _vehicle_name(self) -> str:
        return self.components.names.get("vehicle", "vehicle")

    def _plan(self, state: VehicleState, warm_left: int):
        planner = self.components.planner
        name = self.components.names["planner"]
        t0 = time.perf_counter()
        with plugin_call("planner", name):
            warm = planner.straight_plan(state) if warm_left > 0 else None
        if warm is not None and not self._path_keeps_clearance(warm):
            # The paper flies its warm-start plans unchecked; here a straight plan must clear what
            # the first frames already mapped, else the warm start ends and the planner decides.
            self.warm_start_cut_at = self.replans
            warm = None
        if warm is not None:
            result = warm
        else:
            with plugin_call("planner", name, self.current_frame_index):
                if self._planner_takes_deadline and self.config.run.plan_deadline_s is not None:
                    result = planner.plan(state, self.goal_world_m, self.components.map,
                                          deadline=Deadline.after(self.config.run.plan_deadline_s))
                else:
                    result = planner.plan(state, self.goal_world_m, self.components.map)
        self.timer.add({"plan_ms": (time.perf_counter() - t0) * 1e3})
        self._check_result(result, f"planner plugin {name!r}")
        self.replans += 1
        self.last_result = result
        self._call_hook("mononav_plan_computed", run=self, state=state, result=result)
        return result

    def _path_keeps_clearance(self, plan, floor_m: Optional[float] = None) -> bool:
        """Whether every point of ``plan.path_world_m`` keeps ``floor_m`` (default: the planner's
        required clearance) from the map's occupied cells."""
        if not isinstance(plan, Plan):
            return True
        points = _densified(np.asarray(plan.path_world_m, dtype=float).reshape(-1, 3),
                            0.5 * float(self.components.map.voxel_size_m))
        if not len(points):
            return True
        need = float(self.components.planner.required_clearance_m) if floor_m is None else floor_m
        with plugin_call("map", self.components.names.get("map", "map")):
            clearance = np.asarray(self.components.map.clearance(points), dtype=float)
        return bool(np.all(clearance >= need - 1e-9))

    @staticmethod
    def _check_result(result, who: str) -> None:
        if not isinstance(result, (Plan, Stop)):
            raise PluginFailure(f"{who} returned {type(result).__name__}, expected Plan or Stop")
        if isinstance(result, Plan) and not result.setpoints:
            raise PluginFailure(f"{who} returned a Plan without setpoints")

    def _recover(self, stop: Stop, state: VehicleState) -> Plan:
        """A recovery's plan after a planner stop, or the end of the episode (recoveries exhausted)."""
        settings = self.config.run
        recoveries = self.components.recoveries
        who = "monitor stop" if stop.code is StopCode.COLLISION_MONITOR else "planner stop"
        if not recoveries:
            raise _EpisodeEnd(Outcome.STOPPED, f"{who}: {stop.reason}", stop.code)
        if self._spell is None:
            goal_distance = None if self.goal_world_m is None else float(np.linalg.norm(state.position_m - self.goal_world_m))
            self._spell = _BlockedSpell(np.array(state.position_m, dtype=float), goal_distance)
        spell = self._spell
        total = sum(self.recovery_counts.values())
        if total < settings.max_recoveries:
            flown = np.array(self.path_estimated) if self.path_estimated else np.asarray(state.position_m)[None, :]
            for name, recovery in recoveries:
                request = RecoveryRequest(
                    state=state, goal_world_m=self.goal_world_m, map=self.components.map, stop=stop,
                    flown_path_world_m=flown, attempt=spell.attempts.get(name, 0), tried=tuple(spell.tried),
                    min_clearance_m=float(self.components.planner.required_clearance_m),
                )
                t0 = time.perf_counter()
                with plugin_call("recovery", name):
                    plan = recovery.attempt(request)
                self.timer.add({"recovery_ms": (time.perf_counter() - t0) * 1e3})
                if plan is None:
                    continue
                if not isinstance(plan, Plan) or not plan.setpoints:
                    raise PluginFailure(f"recovery plugin {name!r} returned {type(plan).__name__}; expected a Plan with setpoints or None")
                # The core holds every recovery to one rule, whoever wrote it: its path never comes
                # closer to an obstacle than min(c, the clearance where it starts).
                with plugin_call("map", self.components.names.get("map", "map")):
                    here = float(np.asarray(self.components.map.clearance(np.asarray(state.position_m, float)[None, :]))[0])
                floor = min(float(self.components.planner.required_clearance_m), here)
                if not self._path_keeps_clearance(plan, floor):
                    self.recovery_log.append({"recovery": name, "stop_code": stop.code.value, "rejected":
                                              f"its path comes closer than {floor:.3f} m to an occupied cell",
                                              "time_s": rounded(self.components.vehicle.clock_s())})
                    continue
                spell.attempts[name] = spell.attempts.get(name, 0) + 1
                spell.tried.append(name)
                self.recovery_counts[name] = self.recovery_counts.get(name, 0) + 1
                self.recovery_log.append({"recovery": name, "stop_code": stop.code.value,
                                          "time_s": rounded(self.components.vehicle.clock_s())})
                self._call_hook("mononav_plan_computed", run=self, state=state, result=plan)
                return plan
        tried = ", ".join(f"{n} x{spell.tried.count(n)}" for n in dict.fromkeys(spell.tried)) or "none applied"
        capped = f" (limit of {settings.max_recoveries} recoveries per run reached)" if total >= settings.max_recoveries else ""
        raise _EpisodeEnd(Outcome.STOPPED, f"{who}: {stop.reason}; recoveries tried: {tried}{capped}",
                          StopCode.RECOVERIES_EXHAUSTED)

    def _end_spell_if_moved(self, state: VehicleState) -> None:
        """A blocked spell ends once planner plans have made progress: with a goal, the vehicle is
        ``recovery_reset_distance_m`` closer to it than where the spell began (wandering toward
        frontiers and back, as in a dead end, does not reset the recoveries' attempts); without
        one, that far from where the spell began."""
        spell = self._spell
        if spell is None:
            return
        reset = self.config.run.recovery_reset_distance_m
        if spell.goal_distance_m is not None and self.goal_world_m is not None:
            progressed = spell.goal_distance_m - float(np.linalg.norm(state.position_m - self.goal_world_m)) >= reset
        else:
            progressed = float(np.linalg.norm(state.position_m - spell.origin_world_m)) >= reset
        if progressed:
            self._spell = None

    def _sense(self, fuse: bool = True):
        """Observe and (with ``fuse``) process the frame through the pipeline, firing the frame
        hook; returns (state, vehicle time, the observation's frame or None)."""
        vehicle = self.components.vehicle
        with plugin_call("vehicle", self._vehicle_name):
            observation = vehicle.observe()
            now = vehicle.clock_s()
        state = observation.state
        self._last_state = state
        self.path_estimated.append(np.array(state.position_m, dtype=float))
        frame_s = now
        if fuse and self.depth_worker is not None:
            # Submit this frame, fuse whichever estimate is ready, at its own frame's pose.
            fusion = self.depth_worker.step(observation, now, vehicle.clock_s)
            record = fusion.record if fusion is not None else None
            if fusion is not None:
                frame_s = fusion.job.observed_s  # the watchdog measures the fused depth's age
                self.timer.add({"depth_latency_ms": fusion.latency_s * 1e3})
        else:
            record = self.pipeline.process(observation) if fuse else None
        if record is not None:
            self.timer.add(record.timings_ms)
            self._blind.frame(depth_quality(record.depths), frame_s)
            self.monitor.add_frame(record, now)
            self.fused_frame_index = record.observation.frame.index
            self._call_hook("mononav_frame_processed", frame=record.observation.frame.index, run=self, record=record)
        if observation.frame is not None:
            self.current_frame_index = observation.frame.index
        return state, now, observation.frame

    def _observe(self) -> VehicleState:
        """Sense, then run the watchdogs and the end checks of an episode; returns the state."""
        vehicle = self.components.vehicle
        settings = self.config.run
        state, now, _ = self._sense()
        if self._stop_request is not None:
            raise _EpisodeEnd(Outcome.STOPPED, f"stop requested: {self._stop_request}", StopCode.REQUESTED)
        if self.goal_world_m is not None and np.linalg.norm(state.position_m - self.goal_world_m) <= settings.goal_tolerance_m:
            raise _EpisodeEnd(Outcome.GOAL_REACHED, f"within {settings.goal_tolerance_m} m of the goal")
        if vehicle.finished():
            raise _EpisodeEnd(Outcome.STOPPED, "the vehicle has no more data (end of recording)", StopCode.END_OF_RECORDING)
        blind = self._blind.check(now)
        if blind is not None:
            raise _EpisodeEnd(Outcome.STOPPED, blind, StopCode.BLIND_FLIGHT)
        if now - self._t_start >= settings.max_time_s:
            raise _EpisodeEnd(Outcome.TIMEOUT, f"time limit of {settings.max_time_s} s reached", StopCode.TIMEOUT)
        return state

    def _fly(self, setpoint: Setpoint, state: VehicleState, phase: str, noted: Optional[MonitorDecision] = None) -> None:
        """Validate, monitor and fly one setpoint; record it; end the episode on a collision or
        landing request. Raises :class:`_MonitorStop` when the collision monitor stops it
        (nothing flown); ``noted``: a monitor decision to record on this step (the stop's hover)."""
        vehicle = self.components.vehicle
        who = "recovery" if phase == "recovery" else "planner"
        try:
            setpoint, clamped = validate_setpoint(
                setpoint, vehicle.setpoint_limits, clamp=self.config.run.setpoint_limits == "clamp",
                check_limits=not vehicle.commands_ignored,
            )
        except SetpointRejected as exc:
            name = self.components.names["planner"] if who == "planner" else (self._spell.tried[-1] if self._spell and self._spell.tried else "?")
            raise _EpisodeEnd(Outcome.ERROR, f"{who} plugin {name!r} gave an unflyable setpoint: {exc}",
                              StopCode.INVALID_SETPOINT) from None
        self.setpoints_clamped += int(clamped)
        decision = noted
        if phase != "hold" and self.monitor.active:
            t0 = time.perf_counter()
            checked = self.monitor.check(setpoint, state, vehicle.clock_s(), self._map_clearance)
            if checked.zone is not None and checked.zone != STOP:
                # A slowed setpoint is slower and no longer than the limits allow (the monitor
                # keeps duration / scale <= max_duration_s): validated again all the same.
                try:
                    validate_setpoint(checked.setpoint, vehicle.setpoint_limits, clamp=False,
                                      check_limits=not vehicle.commands_ignored)
                except SetpointRejected as exc:
                    checked = self.monitor.refused(checked, str(exc), vehicle.clock_s())
            self.timer.add({"monitor_ms": (time.perf_counter() - t0) * 1e3})
            if checked.zone == STOP:
                raise _MonitorStop(checked)
            if checked.zone is not None:
                decision, setpoint = checked, checked.setpoint
        before = vehicle.clock_s()
        with plugin_call("vehicle", self._vehicle_name, self.current_frame_index):
            events = vehicle.apply(setpoint)
            after = vehicle.clock_s()
            step_state = vehicle.true_state()
        self.monitor.flown(setpoint, before)
        self.steps += 1
        rec = StepRecord(self.steps, after, state, step_state, setpoint, self.replans, events, phase, decision)
        self._call_hook("mononav_step", run=self, record=rec)
        if step_state is not None:
            self.path_true.append(np.array(step_state.position_m, dtype=float))
        if events.collision:
            raise _EpisodeEnd(Outcome.COLLISION, events.message or "the vehicle hit an obstacle",
                              collision_point=events.collision_point_world_m)
        if events.must_land:
            raise _EpisodeEnd(Outcome.STOPPED, events.message or "the vehicle asked to land", StopCode.VEHICLE_LANDING)
        frozen = self._clock.step(before, after)
        if frozen is not None:
            raise _EpisodeEnd(Outcome.STOPPED, frozen, StopCode.FROZEN_CLOCK)
        if self._stop_request is not None:
            raise _EpisodeEnd(Outcome.STOPPED, f"stop requested: {self._stop_request}", StopCode.REQUESTED)

    def _navigate(self) -> None:
        """The loop proper; ends by raising :class:`_EpisodeEnd` (or a failure)."""
        settings = self.config.run
        vehicle = self.components.vehicle
        pending: deque = deque()
        pending_phase = "flight"
        warm_left = settings.warm_start_plans
        plan_started_s = self._t_start
        while True:
            state = self._observe()
            now = vehicle.clock_s()
            if not vehicle.autonomous:
                # Manual control: keep mapping, hold position; plan afresh once autonomy starts.
                pending.clear()
                self._fly(Setpoint(0.0, 0.0, 0.0, state.height_m, HOLD_STEP_S), state, "hold")
                continue
            period_over = (settings.replan_period_s is not None and pending_phase == "flight"
                           and now - plan_started_s >= settings.replan_period_s)
            if self._monitor_stop is not None:
                # The monitor stopped and the vehicle hovered: the recoveries take over, as after a planner Stop.
                stop, self._monitor_stop = self._monitor_stop, None
                result, pending_phase = self._recover(stop, state), "recovery"
                pending = deque(result.setpoints)
                plan_started_s = now
            elif not pending or period_over:
                if pending_phase == "flight":
                    self._end_spell_if_moved(state)
                if settings.max_replans is not None and self.replans >= settings.max_replans:
                    raise _EpisodeEnd(Outcome.TIMEOUT, f"replan limit of {settings.max_replans} reached", StopCode.TIMEOUT)
                result = self._plan(state, warm_left)
                warm_left = 0 if self.warm_start_cut_at is not None else max(0, warm_left - 1)
                if isinstance(result, Stop):
                    result, pending_phase = self._recover(result, state), "recovery"
                else:
                    pending_phase = "flight"
                pending = deque(result.setpoints)
                plan_started_s = now
            try:
                self._fly(pending.popleft(), state, pending_phase)
            except _MonitorStop as stop:
                pending.clear()
                warm_left = 0  # no more blind straight plans once the monitor has stopped one
                self._hover_after_monitor_stop(stop.decision, state)
                continue
            if not pending:
                pending_phase = "flight"

    def _hover_after_monitor_stop(self, decision: MonitorDecision, state: VehicleState) -> None:
        """Hover (recorded with the stop's decision), dropping the rest of the plan. The first
        monitor stop of a blocked spell gets the planner a fresh plan on the newest map (the
        stopped plan may predate the frames that show the obstacle); any later one in the spell
        goes to the recoveries (code ``collision_monitor``). A spell ends as after a planner stop:
        once planner plans have brought the vehicle ``recovery_reset_distance_m`` closer to the goal."""
        hover_s = min(self.config.run.collision_monitor.hover_s, float(self.components.vehicle.setpoint_limits.max_duration_s))
        hold = Setpoint(0.0, 0.0, 0.0, float(decision.setpoint.height_m), hover_s)
        self._fly(hold, state, "monitor", noted=decision)
        if self._spell is None:
            goal_distance = None if self.goal_world_m is None else float(np.linalg.norm(state.position_m - self.goal_world_m))
            self._spell = _BlockedSpell(np.array(state.position_m, dtype=float), goal_distance)
        if self._spell.monitor_replanned:
            self._monitor_stop = Stop(decision.reason, StopCode.COLLISION_MONITOR)
        self._spell.monitor_replanned = True

    # -- the episode ---------------------------------------------------------------------------
    def execute(self) -> dict:
        """Fly the episode; always lands, closes and returns the summary dict (never raises for
        plugin failures: they become outcome 'error'; a signal becomes 'interrupted')."""
        vehicle = self.components.vehicle
        outcome, reason, error, code, collision_point, failure = Outcome.ERROR, "", None, None, None, None
        wall_start = time.perf_counter()
        self._t_start = None
        started = False
        self.goal_world_m = self._resolve_goal()  # a bad goal is a config error: before anything starts
        landing = Landing()
        try:
            try:
                self._call_hook("mononav_run_start", run=self)
                with plugin_call("vehicle", self._vehicle_name):
                    state = vehicle.start()
                started = True
                self._last_state = state
                self._t_start = vehicle.clock_s()
                self._blind.start(self._t_start)
                true0 = vehicle.true_state()
                if true0 is not None:
                    self.path_true.append(np.array(true0.position_m, dtype=float))
                self._navigate()
            except _EpisodeEnd as end:
                outcome, reason, code, collision_point = end.outcome, end.reason, end.code, end.collision_point
                if outcome is Outcome.ERROR:
                    error = reason
            except RunInterrupted as exc:
                outcome = Outcome.INTERRUPTED
                reason = "interrupted by the user (Ctrl-C)" if exc.signal_name == "SIGINT" else f"terminated by {exc.signal_name}"
            except KeyboardInterrupt:
                outcome, reason = Outcome.INTERRUPTED, "interrupted by the user (Ctrl-C)"
            except PluginFailure as exc:
                outcome, reason, error = Outcome.ERROR, str(exc), str(exc)
                failure = {"kind": exc.kind, "name": exc.name, "frame": exc.frame}
            except MonoNavError as exc:
                outcome, reason, error = Outcome.ERROR, str(exc), str(exc)
            except MemoryError:
                outcome, reason = Outcome.ERROR, "out of memory"
                error = reason
            except Exception as exc:  # a bug must still land the vehicle and save the run
                outcome, reason, error = Outcome.ERROR, f"{type(exc).__name__}: {exc}", f"{type(exc).__name__}: {exc}"
        except KeyboardInterrupt as exc:  # a signal while the handler above ran
            outcome = Outcome.INTERRUPTED
            reason = reason or f"terminated by {getattr(exc, 'signal_name', 'SIGINT')}"
        with self.signals.shielded():
            if self.depth_worker is not None:
                self.depth_worker.close(0)  # no more frames; landing does not wait for a running estimate
            if started:
                landing = self._safe_ending(outcome)
            if self.depth_worker is not None:
                self.depth_worker.close()
            t_end = self._end_time_s if started else None
            self.result = self._summary(outcome, reason, error, code, failure, collision_point, self._t_start, t_end,
                                        time.perf_counter() - wall_start, landing)
            if self.depth_worker is not None:
                self.result.extra["pipelined_depth"] = self.depth_worker.report()
            self.summary = self.result.to_dict()
            self._call_hook("mononav_run_end", collect=True, run=self, summary=self.summary)
            if self.hook_errors:
                self.summary["hook_errors"] = list(self.hook_errors)
                self._rewrite_summary()
        return self.summary

    def _rewrite_summary(self) -> None:
        """A hook failed at run end after the recorder wrote summary.json: add the failure there
        (through the recorder's writer: atomic, and in place on a full disk)."""
        if self.output_dir is None or not (Path(self.output_dir) / "summary.json").exists():
            return
        from .recorder import RecorderError, write_summary

        try:
            write_summary(self.output_dir, self.summary)
        except RecorderError:
            pass  # the summary already on disk stays valid; the failure is in the returned summary

    def _safe_ending(self, outcome: Outcome) -> Landing:
        """Hover (not after a collision), then land; both recorded as steps with phase hover/land."""
        vehicle = self.components.vehicle
        settings = self.config.run
        landing = Landing()
        self._end_time_s = vehicle.clock_s()
        try:
            true = vehicle.true_state()
        except Exception:
            true = None
        if true is not None:
            self.path_true.append(np.array(true.position_m, dtype=float))
        state = self._last_state
        height = float(state.height_m) if state is not None else 0.0
        try:
            if outcome is not Outcome.COLLISION:
                vehicle.hover(settings.hover_before_land_s)
                landing.hovered = True
                self._record_ending("hover", Setpoint(0.0, 0.0, 0.0, height, max(settings.hover_before_land_s, 1e-6)))
            vehicle.land()
            landing.landed = True
            self._record_ending("land", Setpoint(0.0, 0.0, 0.0, 0.0, 1e-6))
        except BaseException as exc:  # noqa: BLE001 - report whatever stopped the landing
            landing.error = f"{type(exc).__name__}: {exc}"
        return landing

    def _record_ending(self, phase: str, setpoint: Setpoint) -> None:
        vehicle = self.components.vehicle
        try:
            true = vehicle.true_state()
        except Exception:
            true = None
        rec = StepRecord(self.steps, vehicle.clock_s(), self._last_state, true, setpoint, self.replans,
                         StepEvents(message=phase), phase)
        self._call_hook("mononav_step", collect=True, run=self, record=rec)

    def _summary(self, outcome, reason, error, code, failure, collision_point, t_start, t_end, wall_s, landing) -> RunSummary:
        vehicle = self.components.vehicle
        gt, extra = {}, {}
        if self.warm_start_cut_at is not None:
            extra["warm_start_cut_at_replan"] = self.warm_start_cut_at
        try:
            gt = vehicle.ground_truth_summary() or {}
        except Exception as exc:
            extra["ground_truth_error"] = f"{type(exc).__name__}: {exc}"
        est = np.array(self.path_estimated) if self.path_estimated else np.zeros((0, 3))
        true = np.array(self.path_true) if self.path_true else None
        goal = self.goal_world_m

        def path_length(p):
            return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if p is not None and len(p) > 1 else 0.0

        start_est = est[0] if len(est) else None
        end_est = est[-1] if len(est) else None
        start_true = true[0] if true is not None and len(true) else None
        end_true = true[-1] if true is not None and len(true) else None
        start = start_true if start_true is not None else start_est
        end = end_true if end_true is not None else end_est
        progress = progress_to_goal(start, end, goal) if goal is not None and start is not None else None
        progress_est = progress_to_goal(start_est, end_est, goal) if goal is not None and start_est is not None else None
        coll_point = collision_point if collision_point is not None else gt.get("collision_point_world_m")
        try:
            map_stats = self.components.map.stats()
        except Exception as exc:
            map_stats = {"error": f"{type(exc).__name__}: {exc}"}
        flight = rounded(t_end - t_start) if (t_start is not None and t_end is not None) else None
        return RunSummary(
            outcome=outcome,
            reason=reason,
            error=error,
            stop_code=code,
            failure=failure,
            progress_to_goal=rounded(progress),
            progress_to_goal_estimated=rounded(progress_est),
            collisions=1 if outcome is Outcome.COLLISION else 0,
            collision_point_world_m=vector(coll_point),
            min_clearance_m=rounded(gt.get("min_clearance_m")),
            distance_m=rounded(gt.get("true_distance_m", path_length(true) if true is not None else path_length(est))),
            distance_estimated_m=rounded(path_length(est)),
            frames=self.pipeline.frames,
            views_per_frame=len(self.pipeline.retargeter.tables),
            replans=self.replans,
            steps=self.steps,
            recoveries=dict(self.recovery_counts),
            recovery_log=list(self.recovery_log),
            setpoints={"flown": self.steps, "clamped": self.setpoints_clamped},
            depth_quality=self._blind.report(),
            plan_time_median_ms=self.timer.median("plan_ms"),
            sim_time_s=flight if vehicle.is_simulated else None,
            flight_time_s=flight,
            wall_time_s=rounded(wall_s),
            timings_ms=self.timer.means(),
            goal_world_m=vector(goal),
            start_world_m=vector(start),
            final_world_m=vector(end),
            final_estimated_world_m=vector(end_est),
            odometry_error_m=rounded(float(np.linalg.norm(end_est - end_true))) if end_true is not None and end_est is not None else None,
            plugins=dict(self.components.names) | ({"recoveries": [n for n, _ in self.components.recoveries]}
                                                   if self.components.recoveries else {}),
            seed=self.config.seed,
            field_of_view=self.pipeline.retargeter.field_of_view_report(),
            landing=landing,
            map=map_stats,
            collision_monitor=self.monitor.report(),
            extra=extra,
        )
