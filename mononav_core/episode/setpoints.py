"""The path every setpoint takes before the vehicle flies it: validation, then the collision monitor.

Explicit inputs: the setpoint, the vehicle (its limits, clock, whether it ignores commands), the
``run.setpoint_limits`` mode and, for the monitor, the monitor, the state, a map-clearance
function and the stage timer. Whoever commanded the setpoint (planner, warm start, recovery),
it goes through here (loop.py ``Run.fly``).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Optional

import numpy as np

from ..collision_monitor import STOP, CollisionMonitor, MonitorDecision
from ..guards import SetpointRejected, validate_setpoint
from ..interfaces import Vehicle
from ..outcomes import Outcome
from ..types import Setpoint, StopCode, VehicleState
from .records import EpisodeEnd, MonitorStop
from .timer import StageTimer

__all__ = ["validated", "monitored"]


def validated(setpoint: Setpoint, vehicle: Vehicle[Any], mode: str, who: str, name: str) -> tuple[Setpoint, bool]:
    """(the setpoint to fly, whether it was clamped); an unflyable one ends the episode as an
    error naming ``who`` ("planner" / "recovery") plugin ``name``."""
    try:
        return validate_setpoint(setpoint, vehicle.setpoint_limits, clamp=mode == "clamp",
                                 check_limits=not vehicle.commands_ignored)
    except SetpointRejected as exc:
        raise EpisodeEnd(Outcome.ERROR, f"{who} plugin {name!r} gave an unflyable setpoint: {exc}",
                         StopCode.INVALID_SETPOINT) from None


def monitored(monitor: CollisionMonitor, setpoint: Setpoint, state: VehicleState, vehicle: Vehicle[Any],
              clearance: Callable[..., Any], timer: StageTimer, goal_world_m: Optional[np.ndarray] = None, who: str = "planner") -> Optional[MonitorDecision]:
    """The collision monitor's decision for ``setpoint`` (None: fly it as it is); raises
    :class:`MonitorStop` when it stops it. ``goal_world_m`` and ``who`` ("planner" / "recovery")
    feed the monitor's crawl watch."""
    t0 = time.perf_counter()
    checked = monitor.check(setpoint, state, vehicle.clock_s(), clearance, goal_world_m, who)
    if checked.zone is not None and checked.zone != STOP:
        # A slowed setpoint is slower and no longer than the limits allow (the monitor keeps
        # duration / scale <= max_duration_s): validated again all the same.
        try:
            validate_setpoint(checked.setpoint, vehicle.setpoint_limits, clamp=False,
                              check_limits=not vehicle.commands_ignored)
        except SetpointRejected as exc:
            checked = monitor.refused(checked, str(exc), vehicle.clock_s())
    timer.add({"monitor_ms": (time.perf_counter() - t0) * 1e3})
    if checked.zone == STOP:
        raise MonitorStop(checked)
    return checked if checked.zone is not None else None
