"""The navigation loop: sense, retarget, estimate depth, integrate, replan, act.

The same code serves simulated vehicles (simulated clock, deterministic for a seed) and real
ones (wall clock): it only ever calls the Vehicle interface. Hooks fire at each stage (see
hooks.py); the run recorder is one of them.
"""

from __future__ import annotations

import math
import time
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from .config import RunConfig
from .errors import ConfigError, MonoNavError
from .interfaces import Context, DepthEstimator, MapBackend, Planner, Vehicle
from .metrics import progress_to_goal
from .pipeline import FramePipeline, FrameRecord, PluginFailure
from .types import Observation, Plan, Setpoint, StepEvents, Stop, VehicleState

OUTCOMES = ("goal_reached", "stopped", "collision", "timeout", "error", "interrupted")
HOLD_STEP_S = 0.1  # how long one hold setpoint lasts while the vehicle is not autonomous


@dataclass
class Components:
    vehicle: Vehicle
    depth: DepthEstimator
    map: MapBackend
    planner: Planner
    names: dict

    def close(self) -> None:
        for section in ("depth", "map", "planner", "vehicle"):
            _close_reporting(getattr(self, section), self.names.get(section, section))


def _close_reporting(component, name: str) -> None:
    """Close a component; a failure is reported as a warning (cleanup must go on for the rest)."""
    try:
        component.close()
    except Exception as exc:
        warnings.warn(f"closing {name!r} failed: {type(exc).__name__}: {exc}", RuntimeWarning, stacklevel=2)


def check_compatibility(specs: dict) -> list[str]:
    """Reasons why the selected components (classes or built instances) cannot work together."""
    provided = set(getattr(specs["vehicle"], "provides", frozenset()))
    problems = []
    for section in ("depth", "map", "planner"):
        cls = specs[section]
        missing = set(getattr(cls, "requires", frozenset())) - provided
        if missing:
            name = cls.__name__ if isinstance(cls, type) else type(cls).__name__
            problems.append(f"{section} plugin {name} requires {', '.join(sorted(missing))}, which the vehicle does not provide")
    return problems


def build_components(config: RunConfig, output_dir: Optional[Path] = None, uses_depth: bool = True) -> Components:
    """Instantiate the four components of a validated config; config errors name the section.

    ``uses_depth=False`` (replay over a finished map) skips the depth estimator's requirements:
    it is built but never asked for depth."""
    context = Context(seed=config.seed, config_dir=config.config_dir, output_dir=output_dir)
    specs = config.components
    checked = {s: spec.cls for s, spec in specs.items()}
    if not uses_depth:
        checked["depth"] = object
    problems = check_compatibility(checked)
    if problems:
        raise ConfigError(f"{config.source}: {problems[0]}")
    built = {}
    try:
        for section in ("vehicle", "depth", "map", "planner"):
            spec = specs[section]
            try:
                built[section] = spec.cls(spec.params, context)
            except (ValueError, TypeError, OSError) as exc:
                raise ConfigError(f"{config.source}: {section} ({spec.name}): {exc}") from None
    except BaseException:
        for section, c in built.items():
            _close_reporting(c, specs[section].name)
        raise
    comps = Components(names={s: specs[s].name for s in specs}, **built)
    # A built vehicle may provide less than its class (a recording without depth).
    problems = check_compatibility({"vehicle": comps.vehicle, "depth": comps.depth if uses_depth else object,
                                    "map": comps.map, "planner": comps.planner})
    if problems:
        comps.close()
        raise ConfigError(f"{config.source}: {problems[0]}")
    if config.run.warm_start_plans > 0 and type(comps.planner).straight_plan is Planner.straight_plan:
        comps.close()
        raise ConfigError(
            f"{config.source}: run.warm_start_plans: planner {comps.names['planner']!r} has no straight plan; set 0"
        )
    need = comps.planner.required_clearance_m
    if need > comps.map.max_clearance_m + 1e-9:
        comps.close()
        raise ConfigError(
            f"{config.source}: planner asks for clearance {need} m but map.max_clearance_m is "
            f"{comps.map.max_clearance_m} m; raise map.max_clearance_m"
        )
    return comps


@dataclass(frozen=True)
class StepRecord:
    """One flown setpoint."""

    step: int
    time_s: float
    state: VehicleState
    true_state: Optional[VehicleState]
    setpoint: Setpoint
    replan: int
    events: StepEvents


@dataclass
class StageTimer:
    totals_ms: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def add(self, timings_ms: dict) -> None:
        for k, v in timings_ms.items():
            self.totals_ms[k] = self.totals_ms.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1

    def means(self) -> dict:
        return {k: round(self.totals_ms[k] / self.counts[k], 3) for k in sorted(self.totals_ms)}


class Run:
    """One navigation episode. Passed to every hook as ``run``.

    Attributes hooks may read: ``config``, ``components`` (vehicle, depth, map, planner),
    ``pipeline``, ``output_dir``, ``goal_world_m``, ``path_estimated`` / ``path_true`` (lists
    of positions), ``plans`` (count), ``summary`` (after the end).
    """

    def __init__(self, config: RunConfig, components: Components, plugin_manager, output_dir: Optional[Path] = None,
                 ground_truth_views: bool = False):
        self.config = config
        self.components = components
        self.hook = plugin_manager.hook
        self.output_dir = output_dir
        self.pipeline = FramePipeline(
            components.vehicle.camera, components.depth, components.map, config.retarget,
            ground_truth_views=ground_truth_views, names=components.names,
        )
        self.goal_world_m: Optional[np.ndarray] = None
        self.path_estimated: list[np.ndarray] = []
        self.path_true: list[np.ndarray] = []
        self.timer = StageTimer()
        self.replans = 0
        self.steps = 0
        self.summary: dict = {}
        self.last_result = None
        self._stop_request: Optional[str] = None

    def request_stop(self, reason: str) -> None:
        """Ask the loop to end the episode at the next check (outcome 'stopped'); for hooks
        such as an evaluator that has seen enough frames."""
        self._stop_request = str(reason)

    # -- helpers ------------------------------------------------------------------------------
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

    def _plan(self, state: VehicleState, warm_left: int):
        planner = self.components.planner
        t0 = time.perf_counter()
        try:
            if warm_left > 0:
                result = planner.straight_plan(state)
            else:
                result = planner.plan(state, self.goal_world_m, self.components.map)
        except MonoNavError:
            raise
        except Exception as exc:
            raise PluginFailure(f"planner plugin {self.components.names['planner']!r} failed: {type(exc).__name__}: {exc}") from exc
        self.timer.add({"plan_ms": (time.perf_counter() - t0) * 1e3})
        if not isinstance(result, (Plan, Stop)):
            raise PluginFailure(f"planner plugin {self.components.names['planner']!r} returned {type(result).__name__}, expected Plan or Stop")
        if isinstance(result, Plan) and not result.setpoints:
            raise PluginFailure(f"planner plugin {self.components.names['planner']!r} returned a Plan without setpoints")
        self.replans += 1
        self.last_result = result
        self.hook.mononav_plan_computed(run=self, state=state, result=result)
        return result

    # -- the loop -----------------------------------------------------------------------------
    def execute(self) -> dict:
        """Fly the episode; always lands, closes and returns the summary (never raises for
        plugin failures: they become outcome 'error')."""
        settings = self.config.run
        vehicle = self.components.vehicle
        outcome, reason, error = "error", "", None
        collision_point = None
        wall_start = time.perf_counter()
        t_start = None
        started = False
        self.goal_world_m = self._resolve_goal()  # a bad goal is a config error: before anything starts
        self.hook.mononav_run_start(run=self)
        try:
            state = vehicle.start()
            started = True
            t_start = vehicle.clock_s()
            true0 = vehicle.true_state()
            if true0 is not None:
                self.path_true.append(np.array(true0.position_m, dtype=float))
            pending: deque = deque()
            warm_left = settings.warm_start_plans
            plan_started_s = t_start
            while True:
                observation = vehicle.observe()
                state = observation.state
                self.path_estimated.append(np.array(state.position_m, dtype=float))
                record = self.pipeline.process(observation)
                if record is not None:
                    self.timer.add(record.timings_ms)
                    self.hook.mononav_frame_processed(run=self, record=record)
                now = vehicle.clock_s()
                if self._stop_request is not None:
                    outcome, reason = "stopped", f"stop requested: {self._stop_request}"
                    break
                if self.goal_world_m is not None:
                    if np.linalg.norm(state.position_m - self.goal_world_m) <= settings.goal_tolerance_m:
                        outcome, reason = "goal_reached", f"within {settings.goal_tolerance_m} m of the goal"
                        break
                if vehicle.finished():
                    outcome, reason = "stopped", "the vehicle has no more data (end of recording)"
                    break
                if now - t_start >= settings.max_time_s:
                    outcome, reason = "timeout", f"time limit of {settings.max_time_s} s reached"
                    break
                if not vehicle.autonomous:
                    # Manual control: keep mapping, hold position; plan afresh once autonomy starts.
                    pending.clear()
                    events = vehicle.apply(Setpoint(0.0, 0.0, 0.0, state.height_m, HOLD_STEP_S))
                    if events.collision or events.must_land:
                        outcome = "collision" if events.collision else "stopped"
                        reason = events.message or outcome
                        collision_point = events.collision_point_world_m
                        break
                    continue
                period_over = settings.replan_period_s is not None and now - plan_started_s >= settings.replan_period_s
                if not pending or period_over:
                    if settings.max_replans is not None and self.replans >= settings.max_replans:
                        outcome, reason = "timeout", f"replan limit of {settings.max_replans} reached"
                        break
                    result = self._plan(state, warm_left)
                    warm_left = max(0, warm_left - 1)
                    if isinstance(result, Stop):
                        outcome, reason = "stopped", f"planner stop: {result.reason}"
                        break
                    pending = deque(result.setpoints)
                    plan_started_s = now
                setpoint = pending.popleft()
                events = vehicle.apply(setpoint)
                self.steps += 1
                step_state = vehicle.true_state()
                rec = StepRecord(self.steps, vehicle.clock_s(), state, step_state, setpoint, self.replans, events)
                self.hook.mononav_step(run=self, record=rec)
                if step_state is not None:
                    self.path_true.append(np.array(step_state.position_m, dtype=float))
                if events.collision:
                    outcome, reason = "collision", events.message or "the vehicle hit an obstacle"
                    collision_point = events.collision_point_world_m
                    break
                if events.must_land:
                    outcome, reason = "stopped", events.message or "the vehicle asked to land"
                    break
                if self._stop_request is not None:
                    outcome, reason = "stopped", f"stop requested: {self._stop_request}"
                    break
        except KeyboardInterrupt:
            outcome, reason = "interrupted", "interrupted by the user (Ctrl-C)"
        except MonoNavError as exc:
            outcome, reason, error = "error", str(exc), str(exc)
        except Exception as exc:  # a plugin bug must still land the vehicle and save the run
            outcome, reason, error = "error", f"{type(exc).__name__}: {exc}", f"{type(exc).__name__}: {exc}"
        finally:
            landing_error = None
            if started:
                self._record_end_position()
                try:
                    if outcome != "collision":
                        vehicle.hover(settings.hover_before_land_s)
                    vehicle.land()
                except Exception as exc:
                    landing_error = f"{type(exc).__name__}: {exc}"
        t_end = self._end_time_s if started else None
        self.summary = self._summary(outcome, reason, error, collision_point, t_start, t_end,
                                     time.perf_counter() - wall_start)
        if started and landing_error:
            self.summary["landing_error"] = landing_error
        self.hook.mononav_run_end(run=self, summary=self.summary)
        return self.summary

    def _record_end_position(self) -> None:
        """Where the episode ended (before hovering and landing), estimated and true."""
        vehicle = self.components.vehicle
        self._end_time_s = vehicle.clock_s()
        try:
            true = vehicle.true_state()
        except Exception:
            true = None
        if true is not None:
            self.path_true.append(np.array(true.position_m, dtype=float))

    def _summary(self, outcome, reason, error, collision_point, t_start, t_end, wall_s) -> dict:
        vehicle = self.components.vehicle
        gt, gt_error = {}, None
        try:
            gt = vehicle.ground_truth_summary() or {}
        except Exception as exc:
            gt_error = f"{type(exc).__name__}: {exc}"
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
        summary = {
            "outcome": outcome,
            "reason": reason,
            "error": error,
            "progress_to_goal": _round(progress),
            "progress_to_goal_estimated": _round(progress_est),
            "collisions": 1 if outcome == "collision" else 0,
            "collision_point_world_m": _vec(coll_point),
            "min_clearance_m": _round(gt.get("min_clearance_m")),
            "distance_m": _round(gt.get("true_distance_m", path_length(true) if true is not None else path_length(est))),
            "distance_estimated_m": _round(path_length(est)),
            "frames": self.pipeline.frames,
            "views_per_frame": len(self.pipeline.retargeter.tables),
            "replans": self.replans,
            "steps": self.steps,
            "sim_time_s": _round(t_end - t_start) if (t_start is not None and t_end is not None and vehicle.is_simulated) else None,
            "flight_time_s": _round(t_end - t_start) if (t_start is not None and t_end is not None) else None,
            "wall_time_s": _round(wall_s),
            "timings_ms": self.timer.means(),
            "goal_world_m": _vec(goal),
            "start_world_m": _vec(start),
            "final_world_m": _vec(end),
            "final_estimated_world_m": _vec(end_est),
            "odometry_error_m": _round(float(np.linalg.norm(end_est - end_true))) if end_true is not None and end_est is not None else None,
            "plugins": dict(self.components.names),
            "seed": self.config.seed,
            "field_of_view": self.pipeline.retargeter.field_of_view_report(),
        }
        if gt_error is not None:
            summary["ground_truth_error"] = gt_error
        try:
            summary["map"] = self.components.map.stats()
        except Exception as exc:
            summary["map"] = {"error": f"{type(exc).__name__}: {exc}"}
        return summary


def _round(v, nd: int = 4):
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _vec(v):
    return None if v is None else [round(float(x), 4) for x in np.asarray(v).reshape(-1)]
