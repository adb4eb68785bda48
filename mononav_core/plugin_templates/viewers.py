"""The ``viewers`` template of ``mononav new-plugin``: a trace-and-picture viewer (placeholders: see the package)."""

__all__ = ["VIEWER"]

VIEWER = {
    "$package/__init__.py": '''"""$dist: the ``$name`` viewer (the flight as a CSV trace and an SVG top-down picture)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from pydantic import Field

from mononav_core.hooks import hookimpl
from mononav_core.interfaces import Params, Viewer

__all__ = ["${cls}Viewer"]

COLUMNS = ("step", "time_s", "phase", "x_m", "y_m", "z_m", "yaw_rad", "vx_m_s", "vy_m_s", "yaw_rate_rad_s")


class ${cls}Params(Params):
    every_n_steps: int = Field(1, ge=1, description="Write every n-th flown step (the ending's hover and land always).")
    svg_size_px: int = Field(600, ge=100, le=4000, description="Width and height of the top-down picture.")


class ${cls}Viewer(Viewer):
    """Writes ``$name-trace.csv`` (one row per flown step: time, phase, estimated pose and the
    setpoint) while the run flies, and ``$name-top-down.svg`` (the estimated path, the goal and
    the stops the planner answered) at its end, into the run folder (``context.output_dir``;
    without one the rows are kept in memory only). ``close()`` is safe twice."""

    Params = ${cls}Params

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        self.rows: list[dict] = []
        self.stops: list[tuple[float, float]] = []
        self._file = self._writer = None

    def _folder(self):
        return None if self.context.output_dir is None else Path(self.context.output_dir)

    @hookimpl
    def mononav_run_start(self, run):
        self.rows, self.stops = [], []
        folder = self._folder()
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            self._file = open(folder / "$name-trace.csv", "w", newline="")
            self._writer = csv.DictWriter(self._file, fieldnames=COLUMNS)
            self._writer.writeheader()

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        if type(result).__name__ == "Stop":
            self.stops.append((float(state.position_m[0]), float(state.position_m[1])))

    @hookimpl
    def mononav_step(self, run, record):
        if record.phase not in ("hover", "land") and record.step % self.params.every_n_steps:
            return
        s, sp = record.state, record.setpoint
        row = {"step": record.step, "time_s": round(record.time_s, 4), "phase": record.phase,
               "x_m": round(float(s.position_m[0]), 4), "y_m": round(float(s.position_m[1]), 4),
               "z_m": round(float(s.position_m[2]), 4), "yaw_rad": round(float(s.yaw_rad), 4),
               "vx_m_s": sp.vx_m_s, "vy_m_s": sp.vy_m_s, "yaw_rate_rad_s": sp.yaw_rate_rad_s}
        self.rows.append(row)
        if self._writer is not None:
            self._writer.writerow(row)
            self._file.flush()

    @hookimpl
    def mononav_run_end(self, run, summary):
        summary["${package}_rows"] = len(self.rows)
        folder = self._folder()
        if folder is not None:
            (folder / "$name-top-down.svg").write_text(self.svg(summary.get("goal_world_m")))

    def svg(self, goal=None) -> str:
        """The top-down picture: the path (x right, y up), the goal (a ring), stops (crosses)."""
        size = self.params.svg_size_px
        points = [(r["x_m"], r["y_m"]) for r in self.rows] + list(self.stops)
        if goal is not None:
            points.append((float(goal[0]), float(goal[1])))
        points = points or [(0.0, 0.0)]
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0) * 1.1
        cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2

        def px(x, y):
            return (round((x - cx) / span * size + size / 2, 1), round(size / 2 - (y - cy) / span * size, 1))

        parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}">',
                 f'<rect width="{size}" height="{size}" fill="white"/>']
        path = " ".join(f"{a},{b}" for a, b in (px(r["x_m"], r["y_m"]) for r in self.rows))
        if path:
            parts.append(f'<polyline points="{path}" fill="none" stroke="steelblue" stroke-width="2"/>')
        for x, y in self.stops:
            a, b = px(x, y)
            parts.append(f'<path d="M{a - 5},{b - 5}L{a + 5},{b + 5}M{a - 5},{b + 5}L{a + 5},{b - 5}" stroke="firebrick"/>')
        if goal is not None:
            a, b = px(float(goal[0]), float(goal[1]))
            parts.append(f'<circle cx="{a}" cy="{b}" r="8" fill="none" stroke="seagreen" stroke-width="2"/>')
        scale = size / span
        parts.append(f'<text x="8" y="{size - 8}" font-size="12">1 m = {scale:.0f} px</text></svg>')
        return "\\n".join(parts) + "\\n"

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = self._writer = None
''',
    "tests/test_viewer.py": '''"""The viewer matches the core's hook specs and writes its trace and picture for a run."""

import csv
from types import SimpleNamespace

import numpy as np

from mononav_core.geometry import pose_2d
from mononav_core.hooks import implemented_hooks, make_plugin_manager
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint, Stop, VehicleState
from $package import ${cls}Viewer


def test_hooks_match_the_specs_and_the_files_are_written(tmp_path):
    viewer = ${cls}Viewer(${cls}Viewer.Params(), Context(output_dir=tmp_path))
    pm = make_plugin_manager(extra=[("$name", viewer)])  # refuses misspelt hooks or wrong arguments
    assert {"mononav_run_start", "mononav_step", "mononav_run_end"} <= set(implemented_hooks(viewer))
    pm.hook.mononav_run_start(run=None)
    for k in range(5):
        state = VehicleState(0.1 * k, pose_2d(0.2 * k, 0.05 * k, 0.4, 0.1 * k))
        record = SimpleNamespace(step=k, time_s=0.1 * k, phase="flight", state=state,
                                 setpoint=Setpoint(0.5, 0.0, 0.1, 0.4, 0.1))
        pm.hook.mononav_step(run=None, record=record)
    pm.hook.mononav_plan_computed(run=None, state=state, result=Stop("blocked"))
    summary = {"goal_world_m": [3.0, 1.0, 0.4]}
    pm.hook.mononav_run_end(run=None, summary=summary)
    viewer.close()
    viewer.close()  # safe twice
    assert summary["${package}_rows"] == 5
    with open(tmp_path / "$name-trace.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [0, 1, 2, 3, 4]
    np.testing.assert_allclose([float(r["x_m"]) for r in rows], [0.0, 0.2, 0.4, 0.6, 0.8])
    svg = (tmp_path / "$name-top-down.svg").read_text()
    assert svg.startswith("<svg") and "<polyline" in svg and "<circle" in svg and svg.count("<path") == 1


def test_without_a_run_folder_nothing_is_written():
    viewer = ${cls}Viewer()
    viewer.mononav_run_start(run=None)
    viewer.mononav_run_end(run=None, summary={})
    viewer.close()
    assert viewer.rows == []
''',
}
