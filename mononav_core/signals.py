"""Signals end a run the safe way: SIGINT, SIGTERM and SIGHUP all become :class:`RunInterrupted`
in the main thread, so the loop hovers, lands and saves exactly as for Ctrl-C.

While the safe ending runs (``shielded()``: hovering, landing, writing the summary and the
map), further signals are noted and deferred instead of tearing the ending apart; the process
then exits with the first signal's status once everything is saved.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Optional

__all__ = ["RunInterrupted", "SignalGuard", "exit_status_for"]

_HANDLED = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                             getattr(signal, "SIGHUP", None)) if s is not None)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or a termination signal; ``signal_name`` says which ("SIGINT", "SIGTERM", ...)."""

    def __init__(self, signal_name: str = "SIGINT"):
        super().__init__(signal_name)
        self.signal_name = signal_name


def exit_status_for(signal_name: Optional[str]) -> int:
    """130 for Ctrl-C (the README's promise), 128 + N for other signals (shell convention)."""
    if not signal_name or signal_name == "SIGINT":
        return 130
    number = getattr(signal, signal_name, None)
    return 128 + int(number) if number is not None else 130


class SignalGuard:
    """Installs the handlers (main thread only; elsewhere it does nothing) and restores them."""

    def __init__(self):
        self.received: list[str] = []
        self._shield_depth = 0
        self._previous: dict = {}
        self.active = False

    @property
    def first_signal(self) -> Optional[str]:
        return self.received[0] if self.received else None

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        self.received.append(name)
        if self._shield_depth > 0:
            print(f"mononav: {name} received while landing and saving; finishing that first", file=sys.stderr)
            return
        raise RunInterrupted(name)

    def __enter__(self) -> "SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for s in _HANDLED:
                try:
                    self._previous[s] = signal.signal(s, self._handler)
                except (ValueError, OSError):
                    pass
            self.active = True
        return self

    def __exit__(self, *exc) -> None:
        for s, previous in self._previous.items():
            try:
                signal.signal(s, previous if previous is not None else signal.SIG_DFL)
            except (ValueError, OSError):
                pass
        self._previous.clear()
        self.active = False

    @contextmanager
    def shielded(self):
        """Defer signals for the duration (the safe ending)."""
        self._shield_depth += 1
        try:
            yield
        finally:
            self._shield_depth -= 1


class _NoGuard:
    """Used when nobody installed a SignalGuard (library use, worker threads)."""

    received: list = []
    first_signal = None

    @contextmanager
    def shielded(self):
        yield


NO_GUARD = _NoGuard()
