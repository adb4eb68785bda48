"""How an episode ended: the run's :class:`Outcome` (one per episode, in ``summary.json``).

``Outcome`` is a ``str`` enum, so ``summary["outcome"] == "goal_reached"`` keeps working and the
JSON holds the plain value. The finer cause of a stop is a :class:`mononav_core.types.StopCode`.
"""

from __future__ import annotations

from enum import Enum
from typing import Any, Optional

__all__ = ["Outcome", "EXIT_RUN_ERROR", "EXIT_LANDING_FAILED", "run_exit_status"]


class Outcome(str, Enum):
    GOAL_REACHED = "goal_reached"  # within run.goal_tolerance_m of the goal
    STOPPED = "stopped"  # hovered and landed on purpose (planner stop, watchdog, vehicle, request)
    COLLISION = "collision"  # the vehicle hit something (simulator ground truth / crash report)
    TIMEOUT = "timeout"  # run.max_time_s or run.max_replans reached
    ERROR = "error"  # a plugin failed; the vehicle hovered and landed, the run was saved
    INTERRUPTED = "interrupted"  # Ctrl-C / SIGTERM / SIGHUP; the vehicle hovered and landed

    def __str__(self) -> str:  # f"{outcome}" gives the value, as in summary.json
        return self.value


EXIT_RUN_ERROR = 1  # the run ended in error (after landing and saving), or a hook failed at run end
EXIT_LANDING_FAILED = 3  # the landing itself failed: the vehicle may not have landed


def run_exit_status(summary: dict[str, Any], first_signal: Optional[str] = None) -> tuple[int, Optional[str]]:
    """(exit status, one line for stderr or None) of a run that ended with ``summary``.

    Most serious first: a failed landing (3), an error outcome (1), a signal (130 / 143 / 129,
    also one deferred while landing and saving), a hook that failed at run end (1), an output not written
    (``record_errors`` / ``artifact_errors``: a full disk; 1), else 0."""
    from .signals import exit_status_for

    landing = summary.get("landing") or {}
    if summary.get("flight_time_s") is not None or summary.get("steps"):
        if not landing.get("landed", True):
            return EXIT_LANDING_FAILED, f"mononav: error: {summary.get('error') or 'landing failed'}"
    failure = summary.get("failure") or {}
    if failure.get("stage") == "landing":
        return EXIT_LANDING_FAILED, f"mononav: error: {summary.get('error')}"
    if summary.get("outcome") == Outcome.ERROR.value:
        return EXIT_RUN_ERROR, f"mononav: error: {summary.get('error')}"
    if summary.get("outcome") == Outcome.INTERRUPTED.value or first_signal is not None:
        return exit_status_for(first_signal), None
    hook_errors = summary.get("hook_errors") or []
    if hook_errors:
        more = f" (and {len(hook_errors) - 1} more, in summary.json hook_errors)" if len(hook_errors) > 1 else ""
        return EXIT_RUN_ERROR, f"mononav: error: {hook_errors[0]}{more}"
    # A file the run could not write (a full disk, 24 N5): the flight is saved as far as it
    # could be, but the run's outputs are not whole, so the status says so.
    unsaved = [f"{k}: {v}" for key in ("record_errors", "artifact_errors") for k, v in (summary.get(key) or {}).items()]
    if unsaved:
        more = f" (and {len(unsaved) - 1} more, in summary.json)" if len(unsaved) > 1 else ""
        return EXIT_RUN_ERROR, f"mononav: error: not every output was written: {unsaved[0]}{more}"
    return 0, None
