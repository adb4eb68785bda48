"""Progress display: the one on/off switch, and the live run line (a hook plugin on tqdm).

tqdm is the one progress library: ``reconstruct`` and ``replay`` show tqdm bars, and a live
run shows one tqdm status line updated at each plan.
"""

from __future__ import annotations

import sys
from typing import Optional, TextIO

import numpy as np

from .hooks import hookimpl

__all__ = ["progress_enabled", "ProgressDisplay"]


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


class ProgressDisplay:
    """One status line (time, frames, replans, position, distance to the goal, last answer)."""

    def __init__(self, stream: Optional[TextIO] = None):
        self.stream = stream or sys.stderr
        self._bar = None

    def _line(self):
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(bar_format="{desc}", file=self.stream, leave=True, dynamic_ncols=True)
        return self._bar

    @staticmethod
    def describe(run, state, result) -> str:
        goal = run.goal_world_m
        dist = f" goal {np.linalg.norm(state.position_m - goal):5.2f} m" if goal is not None else ""
        p = state.position_m
        return (f"t={state.time_s:6.2f}s frames={run.pipeline.frames:4d} replans={run.replans:4d}"
                f" pos=({p[0]:5.2f},{p[1]:5.2f},{p[2]:4.2f}){dist} [{type(result).__name__.lower()}]")

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        self._line().set_description_str(self.describe(run, state, result))

    @hookimpl
    def mononav_run_end(self, run, summary):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
