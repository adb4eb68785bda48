"""The fixed-rate schedule of the setpoint threads, the MAVLink rendered camera and the stand-in
(mononav_vehicles/ticker.py), on a clock the test moves: no wall time involved."""

from __future__ import annotations

import pytest

from mononav_vehicles import ticker
from mononav_vehicles.ticker import Ticker


class _Clock:
    """time.monotonic for the ticker, and a stop event whose wait() advances it."""

    def __init__(self) -> None:
        self.now_s = 100.0
        self.waits: list[float] = []
        self.stopped = False

    def monotonic(self) -> float:
        return self.now_s

    def wait(self, delay_s: float) -> bool:
        self.waits.append(delay_s)
        self.now_s += delay_s
        return self.stopped


def test_a_late_ticker_restarts_from_now_instead_of_bursting(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(ticker.time, "monotonic", clock.monotonic)
    t = Ticker(0.05)
    clock.now_s += 0.01  # the iteration's own work
    t.wait(clock)
    assert clock.waits == [pytest.approx(0.04)], "on time: sleeps to the next tick"
    clock.now_s += 0.2  # a stall of four periods
    t.wait(clock)
    t.wait(clock)
    assert clock.waits[1:] == [0.0, pytest.approx(0.05)], "late: no sleep, then one period from now, no burst"


def test_iterations_never_run_ahead_of_one_a_period(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(ticker.time, "monotonic", clock.monotonic)
    t = Ticker(0.05)
    starts = []
    for i in range(40):
        starts.append(clock.now_s)
        clock.now_s += 0.3 if i % 7 == 3 else 0.001  # now and then a stall
        t.wait(clock)
    gaps_s = [b - a for a, b in zip(starts, starts[1:])]
    assert min(gaps_s) >= 0.05 - 1e-9, "n iterations take at least n - 1 periods"
