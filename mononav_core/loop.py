"""The navigation loop: sense, retarget, estimate depth, integrate, replan (or recover), act.

The same code serves simulated vehicles (simulated clock, deterministic for a seed) and real
ones (wall clock): it only ever calls the Vehicle interface. Hooks fire at each stage (see
hooks.py); the run recorder is one of them. :class:`Run` holds one episode's state and its step
operations (``sense``, ``observe``, ``plan``, ``recover``, ``fly``); the parts live in
:mod:`mononav_core.episode`: the step cycle (``navigation``; a playback run brings its own), the
recovery policy, the stage timer, the summary builder and the ending. Assembly (building the
components) lives in :mod:`mononav_core.assembly`; the typed result in :mod:`mononav_core.summary`.

Safety lives here, so that no plugin can forget it (see docs/reliability.md):
- every setpoint is validated before it reaches the vehicle (:mod:`mononav_core.guards`);
- watchdogs stop a blind flight (no valid depth, no frames), a frozen vehicle clock, a frozen
  pose estimate and a pose jump;
- the collision monitor checks every setpoint, whoever commanded it, against the newest depth
  frames and the map before it is flown, and slows it or stops (:mod:`mononav_core.collision_monitor`);
- any failure, signal or plugin ``sys.exit`` ends hovering, then landed, with everything saved;
  the ending's vehicle calls are bounded in time and signals during it escalate after a grace
  period (:mod:`mononav_core.episode.ending`).
"""

from __future__ import annotations

import inspect
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from .assembly import Components, build_components, check_compatibility
from .collision_monitor import CollisionMonitor, MonitorDecision
from .config import RunConfig
from .episode.ending import CallLog, Ended, after_landing, end_flight, ending_for
from .episode.navigation import HOLD_STEP_S, LiveNavigation, Navigation
from .episode.provenance import provenance
from .episode.records import EpisodeEnd, StepRecord
from .episode.setpoints import monitored, validated
from .episode.story import RunStory
from .episode.recovery import RecoveryPolicy, path_keeps_clearance
from .episode.run_end import call_run_end_hooks
from .episode.summary_builder import EpisodeFigures, build_summary
from .episode.timer import StageTimer
from .errors import ConfigError, PluginFailure, plugin_call
from .guards import BlindFlightWatch, EstimateWatch, FrozenClockWatch, depth_quality
from .outcomes import Outcome
from .pipeline import FramePipeline
from .pipelined_perception import DepthWorker
from .signals import NO_GUARD, EndingEscalated
from .summary import Landing, RunSummary
from .types import Deadline, Frame, Plan, Setpoint, StepEvents, Stop, StopCode, VehicleState

if TYPE_CHECKING:
    import pluggy

    from .signals import SignalGuard, _NoGuard

__all__ = ["Run", "StepRecord", "StageTimer", "OUTCOMES", "HOLD_STEP_S", "Components", "build_components",
           "check_compatibility"]

OUTCOMES = tuple(o.value for o in Outcome)


class Run:
    """One navigation episode. Passed to every hook as ``run``.

    Attributes hooks may read: ``config``, ``components`` (vehicle, depth, map, planner,
    recoveries), ``pipeline``, ``output_dir``, ``goal_world_m``, ``path_estimated`` /
    ``path_true`` (lists of positions), ``replans``, ``steps``, ``timer``, ``signals``, ``result``
    (the typed :class:`RunSummary`, after the end) and ``summary`` (its mapping, as written to
    summary.json). ``navigation``: the step cycle (default :class:`LiveNavigation`);
    ``goal_world_m``: a goal that replaces the config's.
    """

    def __init__(self, config: RunConfig, components: Components, plugin_manager: pluggy.PluginManager,
                 output_dir: Optional[Path] = None, ground_truth_views: bool = False,
                 signals: Optional[SignalGuard] = None, *, navigation: Optional[Navigation] = None,
                 goal_world_m: Optional[np.ndarray] = None) -> None:
        self.config, self.components, self.plugin_manager = config, components, plugin_manager
        self.hook = plugin_manager.hook
        self.output_dir = output_dir
        self.signals: SignalGuard | _NoGuard = signals if signals is not None else NO_GUARD
        self.navigation: Navigation = navigation if navigation is not None else LiveNavigation()
        try:
            self.pipeline = FramePipeline(
                components.vehicle.camera, components.depth, components.map, config.retarget,
                ground_truth_views=ground_truth_views, names=components.names,
            )
        except ConfigError as exc:  # e.g. views that see nothing of the camera: name the config file
            raise ConfigError(f"{config.source}: {exc}") from None
        settings, vehicle = config.run, components.vehicle
        self._goal_override = None if goal_world_m is None else np.asarray(goal_world_m, dtype=float)
        self.goal_world_m: Optional[np.ndarray] = None
        self.path_estimated: list[np.ndarray] = []
        self.path_true: list[np.ndarray] = []
        self.timer = StageTimer()
        self.replans = self.steps = self.setpoints_clamped = 0
        self.summary: dict[str, Any] = {}
        self.result: Optional[RunSummary] = None
        self.last_result: Optional[Plan | Stop] = None
        self.warm_start_cut_at: Optional[int] = None  # the replan whose straight warm-start plan was not clear
        self.hook_errors: list[str] = []
        self.start_time_s: Optional[float] = None
        self._started = False
        self._end_time_s: Optional[float] = None
        self._stop_request: Optional[str] = None
        self._last_state: Optional[VehicleState] = None
        self.current_frame_index: Optional[int] = None  # the newest frame observed (hooks may read it)
        self.recovery = RecoveryPolicy(settings, components, self.timer, lambda: self.components.vehicle.clock_s(),
                                       lambda state, plan: self._call_hook("mononav_plan_computed", run=self,
                                                                           state=state, result=plan))
        self._blind = BlindFlightWatch(settings.blind_frames_max, settings.blind_valid_fraction,
                                       None if vehicle.commands_ignored else settings.frame_timeout_s)
        self._clock = FrozenClockWatch(settings.frozen_clock_steps)
        watch = settings.estimate_watch
        flown = vehicle.sends_setpoints and not vehicle.commands_ignored  # else a still pose is no fault
        self.estimate_watch = EstimateWatch(watch.frozen_odometry_s if flown else None,
                                            watch.moving_speed_m_s, watch.pose_jump_m,
                                            float(vehicle.setpoint_limits.max_speed_m_s))
        self.ending_log = CallLog()
        takes = inspect.signature(components.planner.plan).parameters
        self._planner_takes_deadline, self._planner_takes_admissible = "deadline" in takes, "admissible" in takes
        # Depth on a worker thread (run.pipelined_depth): a real-time vehicle keeps being commanded
        # while a slow estimate runs; simulated and playback runs stay sequential (deterministic).
        mode = settings.pipelined_depth
        realtime = not vehicle.is_simulated and not vehicle.commands_ignored
        self.depth_worker: Optional[DepthWorker] = (
            DepthWorker(self.pipeline, settings.frame_timeout_s) if mode == "on" or (mode == "auto" and realtime) else None)
        if self.depth_worker is not None:
            self._blind.frame_source = "fresh fused depth"  # the watch then measures the fused depth's age
        self.fused_frame_index: Optional[int] = None  # the frame the newest fusion used (hooks may read it)
        self.monitor = self._make_monitor()
        self.story = RunStory()  # the --log-level info / debug lines (episode/story.py)

    def _make_monitor(self) -> CollisionMonitor:
        settings, vehicle = self.config.run.collision_monitor, self.components.vehicle
        monitor = CollisionMonitor(settings, np.asarray(vehicle.T_body_camera, dtype=float),
                                   max_duration_s=float(vehicle.setpoint_limits.max_duration_s),
                                   depth_envelope=self.components.depth_envelope)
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

    def check_stop_request(self) -> None:
        if self._stop_request is not None:
            raise EpisodeEnd(Outcome.STOPPED, f"stop requested: {self._stop_request}", StopCode.REQUESTED)

    # -- hooks -------------------------------------------------------------------------------
    def _call_hook(self, name: str, frame: Optional[int] = None, collect: bool = False, **kwargs: Any) -> None:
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

    # -- step operations (the step cycles call these) ---------------------------------------
    def _resolve_goal(self) -> Optional[np.ndarray]:
        if self._goal_override is not None:
            return self._goal_override
        goal, vehicle = self.config.run.goal_m, self.components.vehicle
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

    def plan(self, state: VehicleState, warm_left: int = 0) -> Plan | Stop:
        """The planner's answer (a clear straight warm-start plan while ``warm_left``), checked, counted, announced."""
        planner, name = self.components.planner, self.components.names["planner"]
        t0 = time.perf_counter()
        with plugin_call("planner", name):
            warm = planner.straight_plan(state) if warm_left > 0 else None
        if warm is not None and not path_keeps_clearance(self.components, warm):
            # The paper flies its warm-start plans unchecked; here a straight plan must clear what
            # the first frames already mapped, else the warm start ends and the planner decides.
            self.warm_start_cut_at = self.replans
            warm = None
        result: Plan | Stop
        if warm is not None:
            result = warm
        else:
            kwargs: dict[str, Any] = {}
            if self._planner_takes_deadline and self.config.run.plan_deadline_s is not None:
                kwargs["deadline"] = Deadline.after(self.config.run.plan_deadline_s)
            spell = self.recovery.spell  # after a monitor stop, until the spell ends: plans hear what it would stop
            if (self._planner_takes_admissible and spell is not None and spell.monitor_replans > 0
                    and self.config.run.collision_monitor.check_fresh_plans and self.monitor.active):
                now_s = self.components.vehicle.clock_s()
                kwargs["admissible"] = lambda sp: not self.monitor.would_stop(sp, state, now_s, self._map_clearance)
            with plugin_call("planner", name, self.current_frame_index):
                result = planner.plan(state, self.goal_world_m, self.components.map, **kwargs)
        self.timer.add({"plan_ms": (time.perf_counter() - t0) * 1e3})
        if not isinstance(result, (Plan, Stop)):
            raise PluginFailure(f"planner plugin {name!r} returned {type(result).__name__}, expected Plan or Stop")
        if isinstance(result, Plan) and not result.setpoints:
            raise PluginFailure(f"planner plugin {name!r} returned a Plan without setpoints")
        self.replans += 1
        self.last_result = result
        self.story.plan(self, state, result)
        self._call_hook("mononav_plan_computed", run=self, state=state, result=result)
        return result

    def recover(self, stop: Stop, state: VehicleState) -> Plan:
        """A recovery's plan after ``stop`` (the recovery policy), or the end of the episode."""
        flown = np.array(self.path_estimated) if self.path_estimated else np.asarray(state.position_m)[None, :]
        plan = self.recovery.recover(stop, state, self.goal_world_m, flown)
        self.story.recovery_plan()
        return plan

    def sense(self, fuse: bool = True) -> tuple[VehicleState, float, Optional[Frame]]:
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
            assert record.observation.frame is not None  # a fused observation has its frame
            self.timer.add(record.timings_ms)
            self.story.depth_dropped(self, now, record.observation.frame.index, int(self.pipeline.out_of_range_pixels))
            self._blind.frame(depth_quality(record.depths), frame_s)
            self.monitor.add_frame(record, now)
            self.fused_frame_index = record.observation.frame.index
            self._call_hook("mononav_frame_processed", frame=record.observation.frame.index, run=self, record=record)
        if observation.frame is not None:
            self.current_frame_index = observation.frame.index
        return state, now, observation.frame

    def check_estimate(self, state: VehicleState, now: float) -> None:
        """The estimate watchdogs (frozen odometry, pose jump): stop the flight as blind flight does."""
        problem = self.estimate_watch.observe(state.position_m, state.yaw_rad, now)
        if problem is not None:
            code = StopCode.POSE_JUMP if problem.startswith("pose jump") else StopCode.FROZEN_ODOMETRY
            self.story.watchdog(self, now, code.value.replace("_", " "), problem)
            raise EpisodeEnd(Outcome.STOPPED, problem, code)

    def observe(self) -> VehicleState:
        """Sense, then run the watchdogs and the end checks of an episode; returns the state."""
        vehicle, settings = self.components.vehicle, self.config.run
        state, now, _ = self.sense()
        self.check_stop_request()
        if self.goal_world_m is not None and np.linalg.norm(state.position_m - self.goal_world_m) <= settings.goal_tolerance_m:
            raise EpisodeEnd(Outcome.GOAL_REACHED, f"within {settings.goal_tolerance_m} m of the goal")
        if vehicle.finished():
            raise EpisodeEnd(Outcome.STOPPED, "the vehicle has no more data (end of recording)", StopCode.END_OF_RECORDING)
        blind = self._blind.check(now)
        if blind is not None:
            self.story.watchdog(self, now, "blind flight", blind)
            raise EpisodeEnd(Outcome.STOPPED, blind, StopCode.BLIND_FLIGHT)
        self.check_estimate(state, now)
        assert self.start_time_s is not None  # set by _start
        if now - self.start_time_s >= settings.max_time_s:
            raise EpisodeEnd(Outcome.TIMEOUT, f"time limit of {settings.max_time_s} s reached", StopCode.TIMEOUT)
        return state

    def fly(self, setpoint: Setpoint, state: VehicleState, phase: str, noted: Optional[MonitorDecision] = None) -> None:
        """Validate, monitor and fly one setpoint; record it; end the episode on a collision or
        landing request. Raises :class:`MonitorStop` when the collision monitor stops it
        (nothing flown); ``noted``: a monitor decision to record on this step (the stop's hover)."""
        vehicle = self.components.vehicle
        who = "recovery" if phase == "recovery" else "planner"
        name = self.recovery.last_tried if who == "recovery" else self.components.names["planner"]
        setpoint, clamped = validated(setpoint, vehicle, self.config.run.setpoint_limits, who, name)
        self.setpoints_clamped += int(clamped)
        decision = noted
        if phase != "hold" and self.monitor.active:
            slowed = monitored(self.monitor, setpoint, state, vehicle, self._map_clearance, self.timer,
                               self.goal_world_m, who)
            if slowed is not None:
                decision, setpoint = slowed, slowed.setpoint
            self.story.monitored(self, state.time_s, slowed)
        before = vehicle.clock_s()
        with plugin_call("vehicle", self._vehicle_name, self.current_frame_index):
            events = vehicle.apply(setpoint)
            after = vehicle.clock_s()
            step_state = vehicle.true_state()
        self.monitor.flown(setpoint, before)
        self.estimate_watch.commanded(setpoint)
        self.steps += 1
        rec = StepRecord(self.steps, after, state, step_state, setpoint, self.replans, events, phase, decision)
        self._call_hook("mononav_step", run=self, record=rec)
        if step_state is not None:
            self.path_true.append(np.array(step_state.position_m, dtype=float))
        if events.collision:
            raise EpisodeEnd(Outcome.COLLISION, events.message or "the vehicle hit an obstacle",
                             collision_point=events.collision_point_world_m)
        if events.must_land:
            raise EpisodeEnd(Outcome.STOPPED, events.message or "the vehicle asked to land", StopCode.VEHICLE_LANDING)
        frozen = self._clock.step(before, after)
        if frozen is not None:
            self.story.watchdog(self, after, "frozen clock", frozen)
            raise EpisodeEnd(Outcome.STOPPED, frozen, StopCode.FROZEN_CLOCK)
        self.check_stop_request()

    # -- the episode ---------------------------------------------------------------------------
    def _start(self) -> None:
        vehicle = self.components.vehicle
        self._call_hook("mononav_run_start", run=self)
        with plugin_call("vehicle", self._vehicle_name):
            state = vehicle.start()
            self._started = True
            self._last_state = state
            self.start_time_s = vehicle.clock_s()
            true0 = vehicle.true_state()
        self._blind.start(self.start_time_s)
        if true0 is not None:
            self.path_true.append(np.array(true0.position_m, dtype=float))

    def execute(self) -> dict[str, Any]:
        """Fly the episode; always lands, closes and returns the summary dict (never raises for
        plugin failures: they become outcome 'error'; a signal becomes 'interrupted')."""
        wall_start = time.perf_counter()
        self.goal_world_m = self._resolve_goal()  # a bad goal is a config error: before anything starts
        try:
            try:
                self._start()
                self.navigation.navigate(self)
                ended = Ended(Outcome.STOPPED, "the step cycle ended", StopCode.REQUESTED)
            except BaseException as exc:  # noqa: BLE001 - every ending lands and saves
                ended = ending_for(exc, guarded=self.signals.active)
        except KeyboardInterrupt as exc:  # a signal while the handler above ran
            ended = Ended(Outcome.INTERRUPTED, f"terminated by {getattr(exc, 'signal_name', 'SIGINT')}")
        with self.signals.shielded(self.config.run.ending.signal_grace_s):
            if self.depth_worker is not None:
                self.depth_worker.close(0)  # no more frames; landing does not wait for a running estimate
            landing = self._land(ended.outcome) if self._started else Landing()
            if self.depth_worker is not None:
                self._close_depth_worker()
            self.result = build_summary(after_landing(ended, landing, self._started, self._vehicle_name), landing, self._figures(wall_start),
                                        self.config, self.components, self.pipeline, self.timer,
                                        provenance(self.config))
            if ended.outcome is not self.result.outcome:
                self.result.episode_outcome = {"outcome": ended.outcome.value, "reason": ended.reason}
            self.story.ended(self, self.result)
            call_run_end_hooks(self)
        return self.summary

    def _figures(self, wall_start: float) -> EpisodeFigures:
        # Readings outside the estimator's declared range were dropped before the map (24 N12).
        depth_report = {**self._blind.report(), "out_of_range_pixels": int(self.pipeline.out_of_range_pixels),
                        "depth_envelope": self.components.depth_envelope.describe()}
        reports = {"depth_quality": depth_report, "collision_monitor": self.monitor.report(),
                   "ending": self.ending_log.report(), "estimate_watch": self.estimate_watch.report(),
                   "recoveries": self.recovery}
        if self.depth_worker is not None:
            reports["pipelined_depth"] = self.depth_worker.report()
        return EpisodeFigures(self.path_estimated, self.path_true, self.goal_world_m, self.start_time_s,
                              self._end_time_s if self._started else None, time.perf_counter() - wall_start,
                              self.replans, self.steps, self.setpoints_clamped, self.warm_start_cut_at, reports)

    def _close_depth_worker(self) -> None:
        """Wait (bounded) for the depth worker to end; a worker hung in a plugin is left behind
        (a daemon thread) and said so in ``pipelined_depth.worker_ended``, never an error."""
        try:
            with self.signals.abandonable():
                assert self.depth_worker is not None  # called only when there is one
                self.depth_worker.close(self.config.run.ending.call_timeout_s)
        except EndingEscalated:
            pass

    def _land(self, outcome: Outcome) -> Landing:
        """The safe ending (:func:`~mononav_core.episode.ending.end_flight`), recorded as steps hover / land."""
        height = float(self._last_state.height_m) if self._last_state is not None else 0.0
        landing, self._end_time_s, true = end_flight(self.components.vehicle, self.config.run, outcome, height,
                                                     self.ending_log, self.signals, self._record_ending)
        if true is not None:
            self.path_true.append(np.array(true.position_m, dtype=float))
        return landing

    def _record_ending(self, phase: str, setpoint: Setpoint, time_s: float, true: Optional[VehicleState]) -> None:
        assert self._last_state is not None  # set with _started, and the ending lands only after a start
        rec = StepRecord(self.steps, time_s, self._last_state, true, setpoint, self.replans, StepEvents(message=phase), phase)
        self._call_hook("mononav_step", collect=True, run=self, record=rec)
