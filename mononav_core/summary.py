"""The typed result of one episode: :class:`RunSummary`, written as ``summary.json``.

The loop builds a ``RunSummary``; ``to_dict()`` gives the JSON mapping that the
``mononav_run_end`` hook receives (hooks may add keys to that mapping) and the recorder writes.
Every key of the mapping is a field here, so a reader of ``summary.json`` can rely on them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import Enum
from typing import Any, Optional

import numpy as np

from .outcomes import Outcome
from .types import StopCode

__all__ = ["RunSummary", "Landing", "rounded", "vector"]


@dataclass
class Landing:
    """How the episode's safe ending went: hover (skipped after a collision), then land."""

    hovered: bool = False
    landed: bool = False
    error: Optional[str] = None


@dataclass
class RunSummary:
    outcome: Outcome
    reason: str
    error: Optional[str] = None
    stop_code: Optional[StopCode] = None  # why a 'stopped' (or planner-related 'error') episode ended
    failure: Optional[dict] = None  # {kind, name, frame} of the plugin that failed (outcome 'error')
    progress_to_goal: Optional[float] = None  # the paper's 1 - |x_T - x_g| / |x_0 - x_g| (true path when known)
    progress_to_goal_estimated: Optional[float] = None
    collisions: int = 0
    collision_point_world_m: Optional[list] = None
    min_clearance_m: Optional[float] = None  # true clearance along the flown path (simulator)
    distance_m: Optional[float] = None
    distance_estimated_m: Optional[float] = None
    frames: int = 0
    views_per_frame: int = 0
    replans: int = 0
    steps: int = 0
    recoveries: dict = field(default_factory=dict)  # recovery name -> times flown
    recovery_log: list = field(default_factory=list)  # [{recovery, stop_code, time_s}] in order
    setpoints: dict = field(default_factory=dict)  # {flown, clamped}: core setpoint validation
    depth_quality: dict = field(default_factory=dict)  # blind frames, non-finite / negative pixels
    plan_time_median_ms: Optional[float] = None
    sim_time_s: Optional[float] = None
    flight_time_s: Optional[float] = None
    wall_time_s: Optional[float] = None
    timings_ms: dict = field(default_factory=dict)
    goal_world_m: Optional[list] = None
    start_world_m: Optional[list] = None
    final_world_m: Optional[list] = None
    final_estimated_world_m: Optional[list] = None
    odometry_error_m: Optional[float] = None
    plugins: dict = field(default_factory=dict)
    seed: int = 0
    field_of_view: dict = field(default_factory=dict)
    landing: Landing = field(default_factory=Landing)
    map: dict = field(default_factory=dict)
    collision_monitor: dict = field(default_factory=dict)  # on/off, interventions by zone and source (collision_monitor.py)
    extra: dict = field(default_factory=dict)  # optional keys (ground_truth_error, hook_errors, ...)

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` mapping: enums as their values, ``extra`` merged at the top level."""
        out = {}
        for key, value in asdict(self).items():
            if key == "extra":
                continue
            out[key] = value.value if isinstance(value, Enum) else value
        out.update(self.extra)
        return out


def rounded(v, nd: int = 4) -> Optional[float]:
    """A float for JSON: rounded, None for None / NaN / inf."""
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def vector(v) -> Optional[list]:
    return None if v is None else [round(float(x), 4) for x in np.asarray(v).reshape(-1)]
