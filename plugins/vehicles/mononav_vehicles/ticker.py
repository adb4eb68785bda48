"""A fixed-rate schedule for a thread that must keep a rate without bursting.

The setpoint threads (Crazyflie, MAVLink), the MAVLink vehicle's rendered camera and the
autopilot stand-in each run one iteration a period. After falling behind (a stalled link, a
loaded machine) the schedule restarts from now instead of catching up, so the thread never
runs ahead of one iteration a period: ``n`` iterations take at least ``(n - 1)`` periods.
"""

from __future__ import annotations

import threading
import time

__all__ = ["Ticker"]


class Ticker:
    """``wait(stop)`` after each iteration sleeps to the next tick (``period_s`` after the last),
    or not at all when that is past, then ticks on from now; it returns early once ``stop`` is set."""

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self._next_s = time.monotonic()

    def wait(self, stop: threading.Event) -> None:
        self._next_s += self.period_s
        delay = self._next_s - time.monotonic()
        if delay < 0:  # fell behind: do not burst to catch up
            self._next_s, delay = time.monotonic(), 0.0
        stop.wait(delay)
