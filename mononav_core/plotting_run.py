"""A run's ``top_down.png``: the map, paths, recoveries, end, collision and outcome of a finished run."""

from __future__ import annotations

import csv
import os
import textwrap
from pathlib import Path
from typing import Any, Optional

import numpy as np

from .plotting_top_down import plot_top_down, top_down_figure, world_outline_segments
from .summary import read_summary_key

__all__ = ["OUTCOME_COLOURS", "plot_run_top_down", "run_top_down_figure", "run_picture"]


OUTCOME_COLOURS = {"goal_reached": "tab:green", "collision": "tab:red", "error": "tab:red", "stopped": "tab:purple",
                   "timeout": "0.3", "interrupted": "0.3"}


def _steps_track(steps_csv: Optional[Path]) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """(times, xy) of the step log (true position where known, else the estimate), or None."""
    if steps_csv is None or not Path(steps_csv).is_file():
        return None
    times, xy = [], []
    try:
        with open(steps_csv, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                try:
                    t = float(row["time_s"])
                    x, y = (float(row["true_x_m"]), float(row["true_y_m"])) if row.get("true_x_m") else (
                        float(row["x_m"]), float(row["y_m"]))
                except (KeyError, TypeError, ValueError):
                    continue
                if np.isfinite([t, x, y]).all():
                    times.append(t)
                    xy.append((x, y))
    except (OSError, csv.Error, UnicodeDecodeError):
        return None
    return (np.array(times), np.array(xy)) if times else None


def _at_time(track: tuple[np.ndarray, np.ndarray], t: float) -> Optional[np.ndarray]:
    times, xy = track
    k = int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))
    return xy[k]


def _value(x: object) -> Any:
    return getattr(x, "value", x)


def plot_run_top_down(path: str | os.PathLike[str], run: Any, result: Any, steps_csv: Optional[Path] = None) -> Path:
    """A run's ``top_down.png`` (see the module doc). ``result``: the run's typed summary (or its
    dict); ``steps_csv``: the step log, for where each recovery began."""
    return plot_top_down(path, **run_picture(run, result, steps_csv))


def run_top_down_figure(run: Any, result: Any, steps_csv: Optional[Path] = None) -> Any:
    """The figure :func:`plot_run_top_down` writes (for tests and notebooks)."""
    return top_down_figure(**run_picture(run, result, steps_csv))


def run_picture(run: Any, result: Any, steps_csv: Optional[Path] = None) -> dict[str, Any]:
    """The arguments of :func:`top_down_figure` for a finished run."""
    summary = result if isinstance(result, dict) else (result.to_dict() if hasattr(result, "to_dict") else vars(result))
    paths = {"estimated path": np.array(run.path_estimated).reshape(-1, 3)}
    if run.path_true:
        paths["true path"] = np.array(run.path_true).reshape(-1, 3)
    start = run.path_true[0] if run.path_true else (run.path_estimated[0] if run.path_estimated else None)
    tolerance = getattr(getattr(run.config, "run", None), "goal_tolerance_m", None)
    world = getattr(run.components.vehicle, "world", None)
    segments = None
    if world is not None and getattr(world, "vertices_m", None) is not None and getattr(world, "triangles", None) is not None:
        flown = paths.get("true path", paths["estimated path"])
        z = float(np.median(flown[:, 2])) if len(flown) else 1.0
        segments = world_outline_segments(world.vertices_m, world.triangles, z)
    markers: list[dict[str, Any]] = []
    track = _steps_track(steps_csv)
    for i, entry in enumerate(summary.get("recovery_log") or [], start=1):
        t = entry.get("time_s")
        if track is None or t is None:
            continue
        markers.append({"xy": _at_time(track, float(t)), "marker": "^", "color": "tab:purple", "text": str(i),
                        "label": f"{i}: stop [{entry.get('stop_code')}] -> recovery {entry.get('recovery')}"
                                  + (" (rejected)" if entry.get("rejected") else "")})
    outcome = str(_value(summary.get("outcome")))
    final = paths.get("true path", paths["estimated path"])
    if len(final):
        markers.append({"xy": final[-1, :2], "marker": "s", "color": OUTCOME_COLOURS.get(outcome, "0.3"), "ms": 9,
                        "label": f"end: {outcome}"})
    hit = summary.get("collision_point_world_m")
    if hit is not None:
        markers.append({"xy": np.asarray(hit, dtype=float)[:2], "marker": "X", "color": "tab:red", "ms": 13,
                        "label": "collision"})
    code = summary.get("stop_code")
    head = f"{outcome}" + (f" [{_value(code)}]" if code else "") + (f": {summary.get('reason')}" if summary.get("reason") else "")
    figures = [f"progress {summary['progress_to_goal']:.2f}" if isinstance(summary.get("progress_to_goal"), (int, float)) else None,
               f"flown {summary['distance_m']:.1f} m" if isinstance(summary.get("distance_m"), (int, float)) else None,
               f"{summary['sim_time_s']:.1f} s" if isinstance(summary.get("sim_time_s"), (int, float)) else None,
               f"{summary.get('replans')} replans" if summary.get("replans") is not None else None,
               f"{len(summary.get('recovery_log') or [])} recoveries",
               f"min true clearance {clearance:.2f} m" if isinstance(clearance := read_summary_key(summary, "min_true_clearance_m"), (int, float)) else None]
    title = "\n".join(textwrap.wrap(head, 110)[:3]) + "\n" + ", ".join(f for f in figures if f)
    return dict(occupied_world_m=run.components.map.occupied_points(), paths=paths, start_world_m=start,
                goal_world_m=run.goal_world_m, title=title,
                goal_tolerance_m=tolerance if run.goal_world_m is not None else None,
                world_segments=segments, markers=markers)
