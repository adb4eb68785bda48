"""The typed :class:`~mononav_core.summary.RunSummary` of an episode, from its figures.

Explicit inputs: what ended the episode and how the landing went, the components (vehicle for
ground truth, map for its stats), the flown paths, the counters, and the reports of the parts
(stage timer, recovery policy, watchdogs, collision monitor). Nothing here calls a plugin except
``vehicle.ground_truth_summary()`` and ``map.stats()``, whose failures are recorded, not raised.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from ..metrics import progress_to_goal
from ..outcomes import Outcome
from ..summary import Landing, RunSummary, read_summary_key, rounded, vector
from .ending import Ended

if TYPE_CHECKING:
    from ..assembly import Components
    from ..config import RunConfig
    from ..pipeline import FramePipeline
    from .timer import StageTimer

__all__ = ["EpisodeFigures", "build_summary"]


@dataclass
class EpisodeFigures:
    """What the loop counted during the episode."""

    path_estimated: list[Any]
    path_true: list[Any]
    goal_world_m: Optional[np.ndarray]
    t_start: Optional[float]
    t_end: Optional[float]
    wall_s: float
    replans: int
    steps: int
    setpoints_clamped: int
    warm_start_cut_at: Optional[int] = None
    reports: dict[str, Any] = field(default_factory=dict)  # depth_quality, collision_monitor, ending, estimate_watch, recoveries


def _path_length(p: Optional[np.ndarray]) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if p is not None and len(p) > 1 else 0.0


def _ends(path: list[Any]) -> tuple[Optional[np.ndarray], Optional[np.ndarray], Optional[np.ndarray]]:
    arr = np.array(path) if path else None
    return (arr[0], arr[-1], arr) if arr is not None and len(arr) else (None, None, arr)


def build_summary(ended: Ended, landing: Landing, figures: EpisodeFigures, config: RunConfig, components: Components,
                  pipeline: FramePipeline, timer: StageTimer, provenance: Optional[dict[str, Any]] = None) -> RunSummary:
    vehicle, f = components.vehicle, figures
    gt: dict[str, Any] = {}
    ground_truth_error: Optional[str] = None
    try:
        gt = vehicle.ground_truth_summary() or {}
    except Exception as exc:
        ground_truth_error = f"{type(exc).__name__}: {exc}"
    start_est, end_est, est = _ends(f.path_estimated)
    start_true, end_true, true = _ends(f.path_true)
    est = est if est is not None else np.zeros((0, 3))
    goal = f.goal_world_m
    start = start_true if start_true is not None else start_est
    end = end_true if end_true is not None else end_est
    try:
        map_stats = components.map.stats()
    except Exception as exc:
        map_stats = {"error": f"{type(exc).__name__}: {exc}"}
    flight = rounded(f.t_end - f.t_start) if (f.t_start is not None and f.t_end is not None) else None
    coll_point = ended.collision_point if ended.collision_point is not None else gt.get("collision_point_world_m")
    recoveries = f.reports.get("recoveries")
    return RunSummary(
        outcome=ended.outcome, reason=ended.reason, error=ended.error, stop_code=ended.code, failure=ended.failure,
        progress_to_goal=rounded(progress_to_goal(start, end, goal)
                                 if goal is not None and start is not None and end is not None else None),
        progress_to_goal_estimated=rounded(progress_to_goal(start_est, end_est, goal)
                                           if goal is not None and start_est is not None and end_est is not None else None),
        collisions=1 if ended.outcome is Outcome.COLLISION else 0,
        collision_point_world_m=vector(coll_point),
        min_true_clearance_m=rounded(read_summary_key(gt, "min_true_clearance_m")),  # also a pre-rename vehicle's min_clearance_m
        distance_m=rounded(gt.get("true_distance_m", _path_length(true) if true is not None else _path_length(est))),
        distance_estimated_m=rounded(_path_length(est)),
        frames=pipeline.frames, views_per_frame=len(pipeline.retargeter.tables),
        replans=f.replans, steps=f.steps,
        recoveries=dict(recoveries.counts) if recoveries else {},
        recovery_log=list(recoveries.log) if recoveries else [],
        setpoints={"flown": f.steps, "clamped": f.setpoints_clamped},
        depth_quality=f.reports.get("depth_quality", {}),
        plan_time_median_ms=timer.median("plan_ms"),
        sim_time_s=flight if vehicle.is_simulated else None, flight_time_s=flight, wall_time_s=rounded(f.wall_s),
        timings_ms=timer.means(),
        goal_world_m=vector(goal), start_world_m=vector(start), final_world_m=vector(end),
        final_estimated_world_m=vector(end_est),
        odometry_error_m=(rounded(float(np.linalg.norm(end_est - end_true)))
                          if end_true is not None and end_est is not None else None),
        plugins=dict(components.names) | ({"recoveries": [n for n, _ in components.recoveries]}
                                          if components.recoveries else {}),
        seed=config.seed, field_of_view=pipeline.retargeter.field_of_view_report(),
        landing=landing, map=map_stats,
        collision_monitor=f.reports.get("collision_monitor", {}),
        ending=f.reports.get("ending", {}), estimate_watch=f.reports.get("estimate_watch", {}),
        provenance=dict(provenance or {}),
        warm_start_cut_at_replan=f.warm_start_cut_at, ground_truth_error=ground_truth_error,
        pipelined_depth=f.reports.get("pipelined_depth"),
    )
