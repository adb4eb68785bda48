"""How an episode ended: the run's :class:`Outcome` (one per episode, in ``summary.json``).

``Outcome`` is a ``str`` enum, so ``summary["outcome"] == "goal_reached"`` keeps working and the
JSON holds the plain value. The finer cause of a stop is a :class:`mononav_core.types.StopCode`.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Outcome"]


class Outcome(str, Enum):
    GOAL_REACHED = "goal_reached"  # within run.goal_tolerance_m of the goal
    STOPPED = "stopped"  # hovered and landed on purpose (planner stop, watchdog, vehicle, request)
    COLLISION = "collision"  # the vehicle hit something (simulator ground truth / crash report)
    TIMEOUT = "timeout"  # run.max_time_s or run.max_replans reached
    ERROR = "error"  # a plugin failed; the vehicle hovered and landed, the run was saved
    INTERRUPTED = "interrupted"  # Ctrl-C / SIGTERM / SIGHUP; the vehicle hovered and landed

    def __str__(self) -> str:  # f"{outcome}" gives the value, as in summary.json
        return self.value
