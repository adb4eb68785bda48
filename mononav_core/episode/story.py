"""The story of a run, told through logging (``mononav --log-level info|debug``).

One line per event, at the points where the loop already decides it: a new planner choice (a
plan that repeats the previous choice is a debug line only, so a 10 Hz replan does not flood
the console), a planner stop, the collision monitor's interventions (the start of a slowdown,
each stop), the watchdogs that end a flight, readings dropped outside the estimator's range,
and the episode's end. The recoveries tell their own part (:mod:`.recovery`), the recorder its
files. ``debug`` adds every plan and every slowed setpoint. Logger names sit under
``mononav_core`` (the CLI's ``--log-level`` sets that logger); the default level, warning,
prints none of these lines.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from ..types import Plan, Stop, VehicleState

if TYPE_CHECKING:
    from ..loop import Run
    from ..monitor_settings import MonitorDecision
    from ..summary import RunSummary

__all__ = ["RunStory", "describe_choice", "tell_files"]

log = logging.getLogger(__name__)


def _code(stop: object) -> str:
    code = getattr(stop, "code", None)
    return getattr(code, "value", str(code)) if code is not None else "unknown"


def describe_choice(plan: Plan) -> str:
    """What a plan chose, in words: the planner's segment or primitive, its guidance, the warm start."""
    info = plan.info if isinstance(plan.info, dict) else {}
    parts = []
    if info.get("warm_start"):
        parts.append("warm-start straight plan")
    if info.get("segment") is not None:
        parts.append(f"segment {info['segment']}")
    elif plan.chosen_index is not None:
        parts.append(f"candidate {plan.chosen_index}")
    if info.get("guidance") is not None:
        parts.append(f"guided by {info['guidance']}")
    return ", ".join(parts) or "a plan"


def _choice_key(plan: Plan) -> tuple[Any, ...]:
    info = plan.info if isinstance(plan.info, dict) else {}
    return (bool(info.get("warm_start")), info.get("segment"), plan.chosen_index, info.get("guidance"))


class RunStory:
    """What the run has told so far (to tell only what changed)."""

    def __init__(self) -> None:
        self._choice: Optional[tuple[Any, ...]] = None
        self._held = 0  # plans that repeated the last choice told
        self._slowed = 0  # setpoints slowed in a row by the collision monitor
        self._dropped = 0  # readings dropped outside the estimator's range, so far

    @staticmethod
    def _t(run: Run, time_s: Optional[float]) -> str:
        """The vehicle clock, as in steps.csv and the summary's recovery_log."""
        return f"t={time_s:.2f} s" if time_s is not None else "t=?"

    def plan(self, run: Run, state: VehicleState, result: Plan | Stop) -> None:
        t = self._t(run, getattr(state, "time_s", None))
        if isinstance(result, Stop):
            log.info("%s planner stop [%s]: %s", t, _code(result), result.reason)
            self._choice, self._held = None, 0
            return
        key = _choice_key(result)
        what = describe_choice(result)
        goal = run.goal_world_m
        to_goal = f", goal {np.linalg.norm(state.position_m - goal):.2f} m away" if goal is not None else ""
        if log.isEnabledFor(logging.DEBUG):
            log.debug("%s plan %d: %s, %d setpoints over %.2f s%s", t, run.replans, what, len(result.setpoints),
                      result.duration_s, to_goal)
        if key != self._choice:
            held = f" (the previous choice held for {self._held + 1} plans)" if self._choice is not None and self._held else ""
            log.info("%s plan %d: %s, %.2f s%s%s", t, run.replans, what, result.duration_s, to_goal, held)
            self._choice, self._held = key, 0
        else:
            self._held += 1

    def recovery_plan(self) -> None:
        """A recovery flew: the next planner plan is told whatever it chooses."""
        self._choice, self._held = None, 0

    def monitored(self, run: Run, time_s: float, decision: Optional[MonitorDecision]) -> None:
        """One setpoint the collision monitor checked: ``decision`` None (flown as commanded) or a slowdown."""
        if decision is None:
            if self._slowed:
                log.debug("%s collision monitor: full speed again after %d slowed setpoints", self._t(run, time_s), self._slowed)
            self._slowed = 0
            return
        free = f", {decision.free_m:.2f} m free" if decision.free_m is not None else ""
        line = (f"{self._t(run, time_s)} collision monitor: slowing to {decision.scale:.0%} "
                f"(limited by {decision.source or '?'}{free})")
        if self._slowed == 0:
            log.info("%s", line)
        else:
            log.debug("%s", line)
        self._slowed += 1

    def monitor_stop(self, run: Run, time_s: float, decision: MonitorDecision, then: str) -> None:
        self._slowed = 0
        self._choice, self._held = None, 0
        reason = str(decision.reason).removeprefix("collision monitor: ")
        log.info("%s collision monitor stop (limited by %s): %s; hovering, then %s", self._t(run, time_s),
                 decision.source or "?", reason, then)

    def watchdog(self, run: Run, time_s: Optional[float], what: str, problem: str) -> None:
        log.info("%s watchdog %s: %s; ending the flight", self._t(run, time_s), what, problem)

    def depth_dropped(self, run: Run, time_s: float, frame: Optional[int], total: int) -> None:
        """The pipeline's running count of readings dropped outside the estimator's range."""
        new, self._dropped = total - self._dropped, total
        if new <= 0:
            return
        level = logging.INFO if new == total else logging.DEBUG  # the first frame with dropped readings
        log.log(level, "%s depth out of range: %d readings of frame %s outside the estimator's declared range "
                "were dropped before the map (%d so far)", self._t(run, time_s), new, frame, total)

    def ended(self, run: Run, result: RunSummary) -> None:
        """The episode's end, after the landing (``result``: the typed summary)."""
        code = getattr(result, "stop_code", None)
        code = f" [{getattr(code, 'value', code)}]" if code is not None else ""
        outcome = getattr(result.outcome, "value", result.outcome)
        log.info("episode ended: %s%s: %s (%d plans, %d setpoints flown)", outcome, code, result.reason,
                 run.replans, run.steps)


def _size(path: Path) -> str:
    try:
        if path.is_dir():
            n = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
        else:
            n = path.stat().st_size
    except OSError:
        return "?"
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def tell_files(folder: str | os.PathLike[str], result: RunSummary, recorded_frames: int) -> None:
    """The run recorder's files, one line each (after summary.json was written the last time)."""
    if not log.isEnabledFor(logging.INFO):
        return
    folder = Path(folder)
    outcome = getattr(result.outcome, "value", result.outcome)
    log.info("wrote %s (outcome %s)", folder / "summary.json", outcome)
    artifacts = result.artifacts or {}
    maps = [Path(artifacts["map"])] if artifacts.get("map") else []
    for key in ("ply", "map_formats"):
        maps += [Path(p) for p in artifacts.get(key) or []]
    if maps:
        log.info("wrote the map: %s", ", ".join(f"{p.name} ({_size(p)})" for p in maps))
    if artifacts.get("top_down"):
        log.info("wrote %s", artifacts["top_down"])
    logs = [n for n in ("config.yaml", "steps.csv", "frames.csv") if (folder / n).exists()]
    if logs:
        log.info("wrote %s", ", ".join(f"{n} ({_size(folder / n)})" for n in logs))
    if (folder / "recording").is_dir():
        log.info("wrote recording/: %d frames (%s)", recorded_frames, _size(folder / "recording"))
    if artifacts.get("removed_by_keep"):
        log.info("output.keep: removed %s", ", ".join(artifacts["removed_by_keep"]))
    for name, why in {**(result.artifact_errors or {}), **(result.record_errors or {})}.items():
        log.info("not written: %s (%s)", name, why)
