"""Progress display: the one on/off switch, and the live run line (a hook plugin on tqdm).

tqdm is the one progress library: ``reconstruct`` and ``replay`` show tqdm bars, and a live
run shows one tqdm status line updated at each plan. Off a terminal (a log file, CI) a live run
with ``output.progress: auto`` prints the same line as plain text instead (:class:`ProgressLines`):
every few seconds of wall time and on each event (a planner or monitor stop, a recovery, the end).
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING, Any, Callable, Optional, TextIO

import numpy as np

from .hooks import hookimpl
from .types import Plan, Stop, VehicleState

if TYPE_CHECKING:
    from tqdm import tqdm

    from .loop import Run, StepRecord

__all__ = ["progress_enabled", "progress_mode", "ProgressDisplay", "ProgressLines", "LINE_PERIOD_S"]

LINE_PERIOD_S = 5.0  # off a terminal: a progress line at least this often (wall time) while the run goes on


def progress_enabled(setting: str, stream: Optional[TextIO] = None) -> bool:
    """``output.progress``: "on", "off", or "auto" (on when ``stream``, default stderr, is a terminal)."""
    if setting == "on":
        return True
    if setting == "off":
        return False
    stream = stream if stream is not None else sys.stderr
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or replaced stream is not a terminal
        return False


def progress_mode(setting: str, stream: Optional[TextIO] = None) -> str:
    """What a live run shows for ``output.progress``: "bar" (the tqdm line: "on", or "auto" on a
    terminal), "lines" ("auto" off a terminal: plain lines, :class:`ProgressLines`) or "off"."""
    if setting == "off":
        return "off"
    return "bar" if setting == "on" or progress_enabled(setting, stream) else "lines"


class ProgressDisplay:
    """One status line (time, frames, replans, position, distance to the goal, last answer)."""

    def __init__(self, stream: Optional[TextIO] = None) -> None:
        self.stream = stream or sys.stderr
        self._bar: Optional[tqdm[Any]] = None

    def _line(self) -> tqdm[Any]:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(bar_format="{desc}", file=self.stream, leave=True, dynamic_ncols=True)
        return self._bar

    @staticmethod
    def describe(run: Run, state: VehicleState, result: Optional[Plan | Stop]) -> str:
        goal = run.goal_world_m
        dist = f" goal {np.linalg.norm(state.position_m - goal):5.2f} m" if goal is not None else ""
        p = state.position_m
        return (f"t={state.time_s:6.2f}s frames={run.pipeline.frames:4d} replans={run.replans:4d}"
                f" pos=({p[0]:5.2f},{p[1]:5.2f},{p[2]:4.2f}){dist} [{type(result).__name__.lower()}]")

    @hookimpl
    def mononav_plan_computed(self, run: Run, state: VehicleState, result: Plan | Stop) -> None:
        self._line().set_description_str(self.describe(run, state, result))

    @hookimpl
    def mononav_run_end(self, run: Run, summary: dict[str, Any]) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class ProgressLines:
    """The progress line as plain text, for a run off a terminal: printed (no carriage return)
    at the first plan, every ``period_s`` of wall time, on each event (a planner stop, a
    recovery's plan, a collision-monitor stop) and once at the end with the outcome."""

    def __init__(self, stream: Optional[TextIO] = None, period_s: float = LINE_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._stream, self.period_s, self._clock = stream, float(period_s), clock
        self._last_line_s: Optional[float] = None
        self._result: Optional[Plan | Stop] = None
        self._state: Optional[VehicleState] = None
        self._recoveries = 0

    @property
    def stream(self) -> TextIO:
        return self._stream if self._stream is not None else sys.stderr  # the current stderr (tests swap it)

    def _print(self, run: Run, state: Optional[VehicleState], event: str = "") -> None:
        if state is None:
            return
        text = ProgressDisplay.describe(run, state, self._result)
        try:
            self.stream.write(text + (f" {event}" if event else "") + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # a closed log file must not end the flight
            pass
        self._last_line_s = self._clock()

    def _due(self) -> bool:
        return self._last_line_s is None or self._clock() - self._last_line_s >= self.period_s

    @hookimpl
    def mononav_plan_computed(self, run: Run, state: VehicleState, result: Plan | Stop) -> None:
        self._result, self._state = result, state
        recoveries = len(getattr(getattr(run, "recovery", None), "log", ()) or ())
        event = ""
        if isinstance(result, Stop):
            event = f"planner stop: {result.reason}"
        elif recoveries != self._recoveries and run.recovery.log[-1].get("rejected") is None:
            event = f"recovery {run.recovery.log[-1]['recovery']}"
        self._recoveries = recoveries
        if event or self._due():
            self._print(run, state, event)

    @hookimpl
    def mononav_step(self, run: Run, record: StepRecord) -> None:
        self._state = record.state if record.state is not None else self._state
        decision = record.monitor
        if decision is not None and decision.zone == "stop" and record.phase == "monitor":
            self._print(run, self._state, f"collision monitor stop: {str(decision.reason).removeprefix('collision monitor: ')}")
        elif self._result is not None and self._due():
            self._print(run, self._state, "")

    @hookimpl
    def mononav_run_end(self, run: Run, summary: dict[str, Any]) -> None:
        outcome = summary.get("outcome") if isinstance(summary, dict) else None
        if self._state is not None and self._result is not None:
            self._print(run, self._state, f"ended: {outcome}")
