"""How an episode ends: what stopped it (:func:`ending_for`), and the landing that cannot be skipped.

The landing (:func:`land`) survives any failure of the vehicle's own calls: ``clock_s``,
``true_state``, ``hover`` and ``land`` each run bounded in time (``run.ending``) and each failure
is recorded; ``land`` is always tried, also when the hover failed; when ``land`` fails or does
not return in time, the vehicle's ``motors_off()`` is called where it offers one (the last, safest
stop). A signal during the ending is deferred for ``run.ending.signal_grace_s``; then the call in
progress is abandoned (:class:`~mononav_core.signals.EndingEscalated`) and the ending goes on.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Optional

from ..errors import MonoNavError, PluginFailure
from ..outcomes import Outcome
from ..signals import NO_GUARD, EndingEscalated, RunInterrupted
from ..summary import Landing
from ..types import Setpoint, StopCode, VehicleState
from .records import EpisodeEnd

if TYPE_CHECKING:
    from ..config import RunSettings
    from ..interfaces import Vehicle
    from ..signals import SignalGuard, _NoGuard

    Guard = SignalGuard | _NoGuard

__all__ = ["Ended", "ending_for", "after_landing", "end_flight", "CallLog", "bounded_call", "land", "MOTORS_OFF"]

MOTORS_OFF = "motors_off"  # the optional vehicle method of the last resort (disarm / stop motors)


@dataclass
class Ended:
    """What ended the episode, before the landing."""

    outcome: Outcome
    reason: str
    error: Optional[str] = None
    code: Optional[StopCode] = None
    failure: Optional[dict[str, Any]] = None
    collision_point: Any = None


def _interrupted(signal_name: str) -> str:
    return "interrupted by the user (Ctrl-C)" if signal_name == "SIGINT" else f"terminated by {signal_name}"


def ending_for(exc: BaseException, guarded: bool = False) -> Ended:
    """The ending an exception out of the step cycle stands for. ``guarded``: a SignalGuard turns
    every signal into :class:`RunInterrupted`, so a bare KeyboardInterrupt came from code, not the user."""
    if isinstance(exc, EpisodeEnd):
        return Ended(exc.outcome, exc.reason, exc.reason if exc.outcome is Outcome.ERROR else None, exc.code,
                     collision_point=exc.collision_point)
    if isinstance(exc, RunInterrupted):
        return Ended(Outcome.INTERRUPTED, _interrupted(exc.signal_name))
    if isinstance(exc, KeyboardInterrupt):
        if not guarded:
            return Ended(Outcome.INTERRUPTED, _interrupted("SIGINT"))
        message = "KeyboardInterrupt raised by the code, not by a signal (no Ctrl-C was pressed)"
        return Ended(Outcome.ERROR, message, message)
    if isinstance(exc, PluginFailure):
        return Ended(Outcome.ERROR, str(exc), str(exc), failure={"kind": exc.kind, "name": exc.name, "frame": exc.frame})
    if isinstance(exc, MonoNavError):
        return Ended(Outcome.ERROR, str(exc), str(exc))
    if isinstance(exc, MemoryError):
        return Ended(Outcome.ERROR, "out of memory", "out of memory")
    message = f"{type(exc).__name__}: {exc}"  # a bug must still land the vehicle and save the run
    return Ended(Outcome.ERROR, message, message)


@dataclass
class CallLog:
    """Every vehicle call of the ending: ``[{call, ok, wall_s, error?}]`` (summary ``ending.calls``)."""

    calls: list[Any] = field(default_factory=list)
    motors_off: Optional[bool] = None  # None: not needed or the vehicle has none; else whether it returned

    def report(self) -> dict[str, Any]:
        return {"calls": list(self.calls), "motors_off": self.motors_off}

    def failures(self) -> list[str]:
        return [f"{c['call']}: {c['error']}" for c in self.calls if not c["ok"]]


def bounded_call(log: CallLog, name: str, fn: Callable[[], Any], timeout_s: float, guard: Guard = NO_GUARD,
                 record_ok: bool = True) -> tuple[bool, Any]:
    """Run ``fn`` on a helper thread and wait at most ``timeout_s``: (returned in time without
    raising, its value). Every outcome is appended to ``log`` and nothing is raised: a deferred
    signal past its grace period (``guard``) abandons the wait, and a KeyboardInterrupt without a
    signal guard is ignored while the wait goes on (the landing first). ``record_ok`` False: log
    the call only when it fails (the clock and ground-truth reads)."""
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - recorded: the ending goes on
            box["error"] = exc

    thread = threading.Thread(target=target, name=f"mononav-ending-{name}", daemon=True)
    t0 = time.monotonic()
    thread.start()
    abandoned = None
    while thread.is_alive():
        left = timeout_s - (time.monotonic() - t0)
        if left <= 0:
            break
        try:
            with guard.abandonable():
                thread.join(left)
        except EndingEscalated as exc:
            abandoned = f"abandoned after {exc.signal_name} and the {exc.grace_s:g} s grace period"
            break
        except KeyboardInterrupt:
            continue
    wall = round(time.monotonic() - t0, 3)
    entry: dict[str, Any] = {"call": name, "ok": False, "wall_s": wall}
    if abandoned is not None:
        entry["error"] = abandoned
    elif thread.is_alive():
        entry["error"] = f"did not return within {timeout_s:g} s"
    elif "error" in box:
        error = box["error"]
        entry["error"] = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
    else:
        entry["ok"] = True
    if record_ok or not entry["ok"]:
        log.calls.append(entry)
    return entry["ok"], box.get("value")


def land(vehicle: Vehicle[Any], settings: RunSettings, hover: bool, log: CallLog, record: Callable[[str, float], None],
         guard: Guard = NO_GUARD) -> Landing:
    """Hover (unless ``hover`` is False: after a collision), then land; each bounded and recorded
    (``record(phase, seconds)`` writes the hover / land step). ``land`` is tried whatever the hover
    did; when it fails, ``motors_off`` where the vehicle has it."""
    ending = settings.ending
    landing = Landing()
    if hover:
        hover_s = settings.hover_before_land_s
        landing.hovered, _ = bounded_call(log, "hover", lambda: vehicle.hover(hover_s), hover_s + ending.call_timeout_s, guard)
        if landing.hovered:
            record("hover", max(hover_s, 1e-6))
    landing.landed, _ = bounded_call(log, "land", vehicle.land, ending.land_timeout_s, guard)
    if landing.landed:
        record("land", 1e-6)
    else:
        motors_off = getattr(vehicle, MOTORS_OFF, None)
        if callable(motors_off):
            log.motors_off, _ = bounded_call(log, MOTORS_OFF, motors_off, ending.call_timeout_s, guard)
    failed = [f for f in log.failures() if f.split(":")[0] in ("hover", "land", MOTORS_OFF)]
    landing.error = "; ".join(failed) or None
    return landing


def after_landing(ended: Ended, landing: Landing, started: bool, vehicle_name: str) -> Ended:
    """A landing that failed makes the run an error naming it (exit 3), whatever ended the episode."""
    if not started or landing.landed:
        return ended
    message = (f"landing failed: vehicle plugin {vehicle_name!r}: {landing.error}; the vehicle may not have landed "
               f"(the episode had ended: {ended.outcome.value}: {ended.reason})")
    return Ended(Outcome.ERROR, message, message, ended.code,
                 {"kind": "vehicle", "name": vehicle_name, "frame": None, "stage": "landing"}, ended.collision_point)


def end_flight(vehicle: Vehicle[Any], settings: RunSettings, outcome: Outcome, hover_height_m: float, log: CallLog,
               guard: Guard, record_step: Callable[[str, Setpoint, float, Optional[VehicleState]], None]) -> tuple[Any, ...]:
    """(landing, the vehicle clock at the end or None, the true state or None): read the clock and
    the truth, then :func:`land` (no hover after a collision). ``record_step(phase, setpoint,
    time_s, true_state)`` records the hover (a hold at ``hover_height_m``) and the land (their own
    reads bounded too)."""
    limit = settings.ending.call_timeout_s
    ok, now = bounded_call(log, "clock_s", vehicle.clock_s, limit, guard, record_ok=False)
    end_s = float(now) if ok and isinstance(now, (int, float)) and math.isfinite(now) else None
    ok, true = bounded_call(log, "true_state", vehicle.true_state, limit, guard, record_ok=False)

    def record(phase: str, duration_s: float) -> None:
        ok_t, t = bounded_call(log, f"clock_s ({phase})", vehicle.clock_s, limit, guard, record_ok=False)
        _, true_now = bounded_call(log, f"true_state ({phase})", vehicle.true_state, limit, guard, record_ok=False)
        h = hover_height_m if phase == "hover" else 0.0
        record_step(phase, Setpoint(0.0, 0.0, 0.0, h, duration_s), float(t) if ok_t else float("nan"), true_now)

    landing = land(vehicle, settings, outcome is not Outcome.COLLISION, log, record, guard)
    return landing, end_s, true if ok else None
