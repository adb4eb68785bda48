"""The typed result of one episode: :class:`RunSummary`, written as ``summary.json``.

The loop builds a ``RunSummary`` (:mod:`mononav_core.episode.summary_builder`); ``to_dict()``
gives the JSON mapping that the ``mononav_run_end`` hook receives and the recorder writes, once,
at the end. Every key of the mapping is a field here, so a reader of ``summary.json`` can rely on
them. Hook plugins extend it through one declared field, ``extras``, keyed by plugin name: a key a
hook adds to the mapping it receives is kept under ``extras[<its plugin name>]`` (or it writes
``summary["extras"][name]`` itself). Optional fields (``OPTIONAL``) appear only when set.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from enum import Enum
from typing import Any, Optional, SupportsFloat

import numpy as np
from numpy.typing import ArrayLike

from .outcomes import Outcome
from .types import StopCode

__all__ = ["RunSummary", "Landing", "JSON", "OPTIONAL", "rounded", "vector", "read_summary_key"]


@dataclass
class Landing:
    """How the episode's safe ending went: hover (skipped after a collision), then land."""

    hovered: bool = False
    landed: bool = False
    error: Optional[str] = None


JSON = Any  # a JSON value: None, bool, int, float, str, list of JSON, dict of str -> JSON


@dataclass
class RunSummary:
    outcome: Outcome
    reason: str
    error: Optional[str] = None
    stop_code: Optional[StopCode] = None  # why a 'stopped' (or planner-related 'error') episode ended
    failure: Optional[dict[str, Any]] = None  # {kind, name, frame} of the plugin that failed (outcome 'error')
    progress_to_goal: Optional[float] = None  # the paper's 1 - |x_T - x_g| / |x_0 - x_g| (true path when known)
    progress_to_goal_estimated: Optional[float] = None
    collisions: int = 0
    collision_point_world_m: Optional[list[Any]] = None
    # The measured true clearance (simulator ground truth: smallest distance of the body centre to the
    # world along the flown path); older summaries call it min_clearance_m (read_summary_key reads both).
    min_true_clearance_m: Optional[float] = None
    distance_m: Optional[float] = None
    distance_estimated_m: Optional[float] = None
    frames: int = 0
    views_per_frame: int = 0
    replans: int = 0
    steps: int = 0
    recoveries: dict[str, Any] = field(default_factory=dict)  # recovery name -> times flown
    recovery_log: list[Any] = field(default_factory=list)  # [{recovery, stop_code, time_s}] in order
    setpoints: dict[str, Any] = field(default_factory=dict)  # {flown, clamped}: core setpoint validation
    depth_quality: dict[str, Any] = field(default_factory=dict)  # blind frames, non-finite / negative pixels
    plan_time_median_ms: Optional[float] = None
    sim_time_s: Optional[float] = None
    flight_time_s: Optional[float] = None
    wall_time_s: Optional[float] = None
    timings_ms: dict[str, Any] = field(default_factory=dict)
    goal_world_m: Optional[list[Any]] = None
    start_world_m: Optional[list[Any]] = None
    final_world_m: Optional[list[Any]] = None
    final_estimated_world_m: Optional[list[Any]] = None
    odometry_error_m: Optional[float] = None
    plugins: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    field_of_view: dict[str, Any] = field(default_factory=dict)
    landing: Landing = field(default_factory=Landing)
    map: dict[str, Any] = field(default_factory=dict)
    collision_monitor: dict[str, Any] = field(default_factory=dict)  # on/off, interventions by zone and source (collision_monitor.py)
    ending: dict[str, Any] = field(default_factory=dict)  # the ending's vehicle calls [{call, ok, wall_s, error?}], motors_off
    estimate_watch: dict[str, Any] = field(default_factory=dict)  # frozen-odometry and pose-jump watchdogs (guards.py)
    provenance: dict[str, Any] = field(default_factory=dict)  # version, commit, date, command line, config hash
    extras: dict[str, JSON] = field(default_factory=dict)  # hook plugins' additions, keyed by plugin name
    # Optional (absent from the mapping while None):
    episode_outcome: Optional[dict[str, Any]] = None  # {outcome, reason} before a failed landing turned it into an error
    warm_start_cut_at_replan: Optional[int] = None
    ground_truth_error: Optional[str] = None
    pipelined_depth: Optional[dict[str, Any]] = None  # the depth worker's report (run.pipelined_depth)
    hook_errors: Optional[list[Any]] = None  # hooks that failed (or were abandoned) at run end
    run_dir: Optional[str] = None  # the recorder's: its folder, what it could not record, what it wrote
    record_errors: Optional[dict[str, Any]] = None
    artifacts: Optional[dict[str, Any]] = None
    artifact_errors: Optional[dict[str, Any]] = None

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` mapping: enums as their values, optional fields only when set."""
        out = {}
        for key, value in asdict(self).items():
            if key in OPTIONAL and value is None:
                continue
            out[key] = value.value if isinstance(value, Enum) else value
        return out

    @classmethod
    def field_names(cls) -> frozenset[str]:
        return frozenset(f.name for f in fields(cls))


OPTIONAL = frozenset({"episode_outcome", "warm_start_cut_at_replan", "ground_truth_error", "pipelined_depth",
                      "hook_errors", "run_dir", "record_errors", "artifacts", "artifact_errors"})


def rounded(v: Optional[SupportsFloat], nd: int = 4) -> Optional[float]:
    """A float for JSON: rounded, None for None / NaN / inf."""
    if v is None:
        return None
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def vector(v: Optional[ArrayLike]) -> Optional[list[Any]]:
    return None if v is None else [round(float(x), 4) for x in np.asarray(v).reshape(-1)]


# Keys renamed since older run folders were written: new name -> old names (read_summary_key).
RENAMED_KEYS = {"min_true_clearance_m": ("min_clearance_m",)}


def read_summary_key(summary: dict[str, Any], key: str, default: Any = None) -> Any:
    """``summary[key]``, or the value under the key's older name in an older summary.json."""
    if key in summary:
        return summary[key]
    for old in RENAMED_KEYS.get(key, ()):
        if old in summary:
            return summary[old]
    return default
