"""Live one-line progress display on a terminal (a hook plugin)."""

from __future__ import annotations

import sys

import numpy as np

from .hooks import hookimpl


class ProgressDisplay:
    def __init__(self, stream=None):
        self.stream = stream or sys.stderr

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        goal = run.goal_world_m
        dist = f" goal {np.linalg.norm(state.position_m - goal):5.2f} m" if goal is not None else ""
        kind = type(result).__name__.lower()
        self.stream.write(
            f"\r t={state.time_s:6.2f}s frames={run.pipeline.frames:4d} replans={run.replans:4d}"
            f" pos=({state.position_m[0]:5.2f},{state.position_m[1]:5.2f},{state.position_m[2]:4.2f}){dist} [{kind}]   "
        )
        self.stream.flush()

    @hookimpl
    def mononav_run_end(self, run, summary):
        self.stream.write("\n")
        self.stream.flush()
