"""The collision monitor's crawl watch (:mod:`mononav_core.collision_monitor`).

A planner's flight that the monitor keeps slowing without getting nearer the goal is a crawl:
left alone it goes on until the run's time limit (issue 30's dead end: slowed toward the end
wall for 60 s; the compact network's turns: 106-183 slowed setpoints, then a timeout). The watch
ends it: a slowed setpoint after ``crawl_s`` without ``crawl_progress_m`` of progress becomes a
monitor stop, which the loop answers as any other (hover, a fresh plan, then the recoveries and,
when none helps, the episode's stop).

Progress is measured as the recovery policy measures it (``recovery_reset_distance_m``): with a
goal, the distance to it (estimated position); without one, the distance from where the crawl
began. A crawl begins at a slowed planner setpoint and ends when ``crawl_s`` pass without any
slowdown; recoveries' setpoints are not watched (``back-off`` flies away from the goal by
design) and a recovery or a stop starts the watch afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["CrawlWatch"]


@dataclass
class CrawlWatch:
    """``crawl_s`` None: off. :meth:`update` for every moving planner setpoint checked."""

    crawl_s: Optional[float]
    progress_m: float
    since_s: Optional[float] = None  # the crawl's start, or its last progress
    best_m: float = math.inf  # the best progress measure since (smaller is better)
    origin_m: Optional[np.ndarray] = None
    last_slowed_s: float = -math.inf

    def _measure(self, position_m: np.ndarray, goal_world_m: Optional[np.ndarray]) -> float:
        if goal_world_m is not None:
            return float(np.linalg.norm(position_m[:2] - np.asarray(goal_world_m, dtype=float)[:2]))
        origin = position_m if self.origin_m is None else self.origin_m
        return -float(np.linalg.norm(position_m[:2] - origin[:2]))

    def update(self, now_s: float, position_m: np.ndarray, goal_world_m: Optional[np.ndarray],
               slowed: bool) -> Optional[float]:
        """The crawl's length in seconds when this setpoint (``slowed`` or not) is to be stopped,
        else None."""
        if self.crawl_s is None:
            return None
        position = np.asarray(position_m, dtype=float).reshape(-1)
        if self.since_s is not None and now_s - self.last_slowed_s > self.crawl_s:
            self.since_s = None  # no slowdown for crawl_s: that crawl is over
        if self.since_s is None:
            if slowed:
                self.since_s, self.last_slowed_s, self.origin_m = now_s, now_s, position.copy()
                self.best_m = self._measure(position, goal_world_m)
            return None
        measure = self._measure(position, goal_world_m)
        if measure <= self.best_m - self.progress_m:
            self.best_m, self.since_s = measure, now_s
        if not slowed:
            return None
        self.last_slowed_s = now_s
        if now_s - self.since_s >= self.crawl_s:
            return now_s - self.since_s
        return None

    def reset(self) -> None:
        self.since_s = None
