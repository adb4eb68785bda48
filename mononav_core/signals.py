"""Signals end a run the safe way: SIGINT, SIGTERM and SIGHUP all become :class:`RunInterrupted`
in the main thread, so the loop hovers, lands and saves exactly as for Ctrl-C.

While the safe ending runs (``shielded()``: hovering, landing, the run-end hooks, writing the
summary and the map), further signals are noted and deferred instead of tearing the ending apart;
the process then exits with the first signal's status once everything is saved. A deferral is
bounded: ``grace_s`` (``run.ending.signal_grace_s``, 10 s) after the first deferred signal, the
call in progress, if it may be abandoned (``abandonable()``: a vehicle call of the landing, a
run-end hook, a map save), is abandoned by :class:`EndingEscalated`, and the timer starts again
for the next one; a further signal abandons it at once. Writing the summary is never abandoned.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Any, Iterator, Optional

__all__ = ["RunInterrupted", "EndingEscalated", "SignalGuard", "exit_status_for", "guard_active", "NO_GUARD"]

_HANDLED = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                             getattr(signal, "SIGHUP", None)) if s is not None)
_ACTIVE: list["SignalGuard"] = []  # the installed guards (at most one in practice)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or a termination signal; ``signal_name`` says which ("SIGINT", "SIGTERM", ...)."""

    def __init__(self, signal_name: str = "SIGINT") -> None:
        super().__init__(signal_name)
        self.signal_name = signal_name


class EndingEscalated(RunInterrupted):
    """A signal deferred during the safe ending outlasted its grace period (or came again): the
    call in progress is abandoned, the ending goes on with its next step."""

    def __init__(self, signal_name: str = "SIGINT", grace_s: float = 0.0) -> None:
        super().__init__(signal_name)
        self.grace_s = grace_s


def exit_status_for(signal_name: Optional[str]) -> int:
    """130 for Ctrl-C (the README's promise), 128 + N for other signals (shell convention)."""
    if not signal_name or signal_name == "SIGINT":
        return 130
    number = getattr(signal, signal_name, None)
    return 128 + int(number) if number is not None else 130


def guard_active() -> bool:
    """Whether a SignalGuard has turned signals into RunInterrupted (then a bare
    KeyboardInterrupt was raised by code, not by the user)."""
    return any(g.active for g in _ACTIVE)


class SignalGuard:
    """Installs the handlers (main thread only; elsewhere it does nothing) and restores them."""

    def __init__(self, grace_s: float = 10.0) -> None:
        self.received: list[str] = []
        self.grace_s = float(grace_s)
        self.escalations = 0
        self._shield_depth = 0
        self._modes: list[str] = []  # innermost last: "abandonable" or "critical"
        self._previous: dict[signal.Signals, Any] = {}
        self._timer: Optional[threading.Timer] = None
        self._timer_lock = threading.Lock()  # no kick is sent once the timer is disarmed
        self._kick = False  # the grace timer re-delivered the first signal (not the user's)
        self._due = False  # a grace period ran out: the next abandonable call is abandoned
        self.active = False

    @property
    def first_signal(self) -> Optional[str]:
        return self.received[0] if self.received else None

    def _handler(self, signum: int, frame: object) -> None:
        name = signal.Signals(signum).name
        if self._kick:
            self._kick, self._due = False, True
        elif self._shield_depth > 0:
            self.received.append(name)
            if self._timer is None and not self._due:
                print(f"mononav: {name} received while landing and saving; finishing that first "
                      f"(at most {self.grace_s:g} s for the call in progress)", file=sys.stderr)
                self._arm()
            else:
                self._due = True  # asked again: abandon the call in progress at once
        else:
            self.received.append(name)
            raise RunInterrupted(name)
        if self._due and self._may_abandon():
            self._escalate()

    def _may_abandon(self) -> bool:
        return self._shield_depth > 0 and bool(self._modes) and self._modes[-1] == "abandonable"

    def _arm(self) -> None:
        main = threading.main_thread().ident
        assert main is not None  # the main thread is running
        number = getattr(signal, self.first_signal or "SIGINT")

        def kick() -> None:
            with self._timer_lock:
                if self._timer is not timer:
                    return
                self._kick = True
                try:
                    signal.pthread_kill(main, number)
                except (OSError, ValueError):
                    self._kick = False

        timer = threading.Timer(self.grace_s, kick)
        timer.daemon = True
        with self._timer_lock:
            self._timer = timer
        timer.start()

    def _disarm(self) -> None:
        with self._timer_lock:
            timer, self._timer = self._timer, None
        if timer is not None:
            timer.cancel()

    def _escalate(self) -> None:
        self._due = False
        self.escalations += 1
        self._disarm()
        self._arm()  # the next abandonable call gets its own grace period
        raise EndingEscalated(self.first_signal or "SIGINT", self.grace_s)

    def __enter__(self) -> "SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for s in _HANDLED:
                try:
                    self._previous[s] = signal.signal(s, self._handler)
                except (ValueError, OSError):
                    pass
            self.active = True
            _ACTIVE.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        self._disarm()
        for s, previous in self._previous.items():
            try:
                signal.signal(s, previous if previous is not None else signal.SIG_DFL)
            except (ValueError, OSError):
                pass
        self._previous.clear()
        self.active = False
        if self in _ACTIVE:
            _ACTIVE.remove(self)

    @contextmanager
    def shielded(self, grace_s: Optional[float] = None) -> Iterator[None]:
        """Defer signals for the duration (the safe ending), each for at most ``grace_s``."""
        if grace_s is not None:
            self.grace_s = float(grace_s)
        self._shield_depth += 1
        try:
            yield
        finally:
            self._shield_depth -= 1
            if self._shield_depth == 0:
                self._disarm()
                self._due = self._kick = False

    @contextmanager
    def abandonable(self) -> Iterator[None]:
        """A part of the ending that a deferred signal may abandon after its grace period
        (raises :class:`EndingEscalated` inside it)."""
        self._modes.append("abandonable")
        try:
            if self._due and self._may_abandon():
                self._escalate()
            yield
        finally:
            self._modes.pop()

    @contextmanager
    def critical(self) -> Iterator[None]:
        """A part of the ending that is never abandoned (writing the summary), even inside an
        abandonable one; a grace period that runs out meanwhile applies to the next abandonable call."""
        self._modes.append("critical")
        try:
            yield
        finally:
            self._modes.pop()


class _NoGuard:
    """Used when nobody installed a SignalGuard (library use, worker threads)."""

    received: list[Any] = []
    first_signal = None
    active = False
    escalations = 0

    @contextmanager
    def shielded(self, grace_s: Optional[float] = None) -> Iterator[None]:
        yield

    @contextmanager
    def abandonable(self) -> Iterator[None]:
        yield

    @contextmanager
    def critical(self) -> Iterator[None]:
        yield


NO_GUARD = _NoGuard()
