"""The collision monitor's slowdown zone counts only the part of the sweep that closes on what
it meets (flight parallel to a wall is not slowed), and its crawl watch turns a slowed flight
that makes no progress into a stop instead of a timeout (mononav_core/monitor_geometry.py
``closing_free_length``, mononav_core/monitor_crawl.py). Synthetic depth frames as in
test_collision_monitor.py; one simulated episode at the end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monitor_helpers import register, wall_episode
from reliability_helpers import fly
from test_collision_monitor import HEIGHT, exact_monitor, frame_record, render_walls, state_at

from mononav_core.collision_monitor import SLOWDOWN, STOP
from mononav_core.monitor_crawl import CrawlWatch
from mononav_core.monitor_geometry import CLOSING_WINDOW_M, closing_free_length, free_length
from mononav_core.types import Setpoint

SP = Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1)  # 0.5 m/s straight ahead (+x)


# -- closing_free_length ---------------------------------------------------------------------------
def test_closing_free_length_only_removes_conflicts_and_keeps_those_that_close():
    """Against the plain footprint (free_length) on seeded random profiles: never an earlier
    conflict; every conflict it reports is nearer than the radius and closing; and every sample
    it skips that the footprint counts is not closing."""
    rng = np.random.default_rng(7)
    h = 0.02
    for _ in range(300):
        n = int(rng.integers(2, 60))
        L = np.arange(n) * h
        d = np.cumsum(rng.normal(0, 0.02, n)) + rng.uniform(0.0, 0.5)
        d[rng.random(n) < 0.05] = np.inf
        radius, rate = rng.uniform(0.1, 0.3), rng.uniform(0.05, 1.0)
        plain, closing = free_length(d, L, radius), closing_free_length(d, L, radius, rate)
        if plain is None:
            assert closing is None
            continue
        assert closing is None or closing >= plain - 1e-12
        need = min(radius, d[0])
        m = int(round(CLOSING_WINDOW_M / h))
        first = None if closing is None else int(round(closing / h)) + 1
        for i in range(1, n if first is None else first + 1):
            before = np.max(d[max(0, i - m):i])
            is_conflict = d[i] < need and d[i] <= before - rate * CLOSING_WINDOW_M
            assert is_conflict == (first == i), (i, first, d[max(0, i - m):i + 1], need)


def test_closing_free_length_cases():
    L = np.arange(35) * 0.02
    scatter = 0.2 - np.abs(np.random.default_rng(0).normal(0, 0.01, len(L)))  # a wall beside, 1 cm scatter
    assert free_length(scatter, L, 0.26) is not None and closing_free_length(scatter, L, 0.26, 0.35) is None
    head_on = 0.8 - L
    assert closing_free_length(head_on, L, 0.26, 0.35) == pytest.approx(free_length(head_on, L, 0.26))
    assert closing_free_length(0.3 - math.sin(math.radians(10)) * L, L, 0.26, 0.35) is None  # 10 degrees: not closing
    assert closing_free_length(0.3 - math.sin(math.radians(30)) * L, L, 0.26, 0.35) == pytest.approx(0.08)
    from_nowhere = np.where(L < 0.4, np.inf, 0.2)
    assert closing_free_length(from_nowhere, L, 0.26, 0.35) == pytest.approx(0.38)
    unknown = head_on.copy()
    unknown[5] = np.nan  # a source that cannot say: a conflict, closing or not
    assert closing_free_length(unknown, L, 0.26, 0.35) == pytest.approx(0.08)
    assert closing_free_length(scatter, L, 0.26, 0.0) == free_length(scatter, L, 0.26)  # rate 0: the footprint


# -- the slowdown zone in the monitor ----------------------------------------------------------------
def _beside(monitor, walls):
    """A frame taken 1 m back (so the wall beside the body now was in view), then 1 m flown."""
    depth, T = render_walls(walls, body_xyyaw=(-1.0, 0.0, 0.0))
    monitor.add_frame(frame_record(depth, T), 0.0)
    monitor.flown(Setpoint(0.5, 0.0, 0.0, HEIGHT, 2.0), 0.0)
    return monitor


def _ragged_wall(y_m=0.2, bump_m=0.03, piece_m=0.2):
    """A wall parallel to the path on the left, its 0.2 m pieces alternately ``bump_m`` back (the
    scatter of readings along a wall); the piece beside the body is set back."""
    xs = np.arange(-3.0, 5.0, piece_m) - piece_m / 2
    return [((x, y_m + (bump_m if k % 2 else 0.0)), (x + piece_m, y_m + (bump_m if k % 2 else 0.0)))
            for k, x in enumerate(xs, start=1)]


def test_flight_parallel_to_a_wall_is_not_slowed():
    # 0.2-0.23 m to the left: in the slowdown zone (0.1 + 0.15 + 0.01 m), not the stop zone (0.16 m).
    walls = _ragged_wall()
    closing = _beside(exact_monitor(max_frame_age_s=5.0), walls)
    footprint = _beside(exact_monitor(max_frame_age_s=5.0, slowdown_closing_rate=0.0), walls)
    assert closing.check(SP, state_at(), 2.0).zone is None
    d = footprint.check(SP, state_at(), 2.0)
    assert d.zone == SLOWDOWN and d.source == "depth"  # the plain footprint slows it (0.23 m, then 0.2 m)


def test_a_wall_the_path_closes_on_is_slowed():
    # The same wall, 30 degrees across the path: it comes from 0.45 m to 0.2 m within the slowdown zone's reach.
    wall = ((-3.0, 2.18), (5.0, -2.44))
    d = _beside(exact_monitor(max_frame_age_s=5.0), [wall]).check(SP, state_at(), 2.0)
    assert d.zone == SLOWDOWN and d.source == "depth"
    # A turn toward the parallel wall closes on it too.
    turn = Setpoint(0.5, 0.0, 1.2, HEIGHT, 0.1)
    d = _beside(exact_monitor(max_frame_age_s=5.0, slow_unseen_turns=False), [((-3.0, 0.3), (5.0, 0.3))]).check(
        turn, state_at(), 2.0)
    assert d.zone is not None


def test_the_stop_zone_still_counts_the_whole_footprint():
    """The closing rule is the slowdown zone's alone: a wall ahead inside the stop zone's reach,
    and a ragged wall beside the body inside the stop zone, get the same decision at any rate."""
    depth, T = render_walls([((0.2, -3.0), (0.2, 3.0))])
    for rate in (0.0, 0.35, 1.0):
        monitor = exact_monitor(slowdown_closing_rate=rate)
        monitor.add_frame(frame_record(depth, T), 0.0)
        assert monitor.check(SP, state_at(), 0.0).zone == STOP
    decisions = [_beside(exact_monitor(max_frame_age_s=5.0, slowdown_closing_rate=rate), _ragged_wall(0.12)).check(
        SP, state_at(), 2.0) for rate in (0.0, 0.35, 1.0)]
    assert decisions[0].zone is not None and decisions[0].source == "depth"
    assert all((d.zone, d.scale, d.free_m) == (decisions[0].zone, decisions[0].scale, decisions[0].free_m) for d in decisions)


# -- the crawl watch ---------------------------------------------------------------------------------
def test_crawl_watch_counts_time_without_progress():
    goal = np.array([10.0, 0.0, 0.4])
    w = CrawlWatch(5.0, 0.5)
    at = lambda x: np.array([x, 0.0, 0.4])  # noqa: E731
    assert w.update(0.0, at(0.0), goal, True) is None  # the crawl begins
    assert w.update(4.9, at(0.4), goal, True) is None  # 0.4 m nearer: not progress yet
    assert w.update(5.0, at(0.4), goal, True) == pytest.approx(5.0)  # 5 s without 0.5 m: stop
    w.reset()
    assert w.update(6.0, at(0.4), goal, True) is None
    assert w.update(9.0, at(1.0), goal, True) is None  # 0.6 m nearer: progress, the clock restarts at 9 s
    assert w.update(13.9, at(1.1), goal, True) is None and w.update(14.0, at(1.1), goal, True) == pytest.approx(5.0)
    # Only a slowed setpoint is stopped, and a crawl ends after crawl_s without any slowdown.
    w = CrawlWatch(5.0, 0.5)
    w.update(0.0, at(0.0), goal, True)
    assert w.update(5.5, at(0.0), goal, False) is None
    assert w.update(11.0, at(0.0), goal, True) is None  # 5.5 s since the last slowdown: a new crawl
    # Without a goal: the distance from where the crawl began.
    w = CrawlWatch(5.0, 0.5)
    w.update(0.0, at(0.0), None, True)
    assert w.update(4.0, at(-0.6), None, True) is None  # 0.6 m away from the start: progress
    assert w.update(8.9, at(-0.9), None, True) is None and w.update(9.0, at(-0.9), None, True) is not None
    off = CrawlWatch(None, 0.5)
    assert all(off.update(t, at(0.0), goal, True) is None for t in range(0, 100, 10))


def _slowing_monitor(**settings):
    """A wall 0.75 m ahead: in the slowdown zone's reach (0.05 + 0.25 + 0.25 + 0.26 m), not the stop zone's."""
    depth, T = render_walls([((0.75, -3.0), (0.75, 3.0))])
    monitor = exact_monitor(max_frame_age_s=10.0, odometry_check=False, **settings)
    monitor.add_frame(frame_record(depth, T), 0.0)
    return monitor


def test_a_crawl_without_progress_becomes_a_stop():
    goal = np.array([5.0, 0.0, 0.4])
    monitor = _slowing_monitor(crawl_s=3.0)
    zones = []
    for k in range(40):  # 4 s of slowed setpoints without moving (the wall holds the vehicle back)
        zones.append(monitor.check(SP, state_at(t=0.1 * k), 0.1 * k, None, goal, "planner"))
    assert all(d.zone == SLOWDOWN for d in zones[:30])
    stopped = [k for k, d in enumerate(zones) if d.zone == STOP]
    assert stopped == [30] and zones[30].source == "crawl" and "slowed for 3.0 s" in zones[30].reason
    assert zones[31].zone == SLOWDOWN  # the watch starts afresh after the stop
    report = monitor.report()
    assert report["stops"] == 1 and report["by_source"]["crawl"] == 1
    # A recovery's setpoints are never crawl-stopped; crawl_s null turns the watch off.
    for who, settings in (("recovery", {"crawl_s": 3.0}), ("planner", {"crawl_s": None})):
        m = _slowing_monitor(**settings)
        assert all(m.check(SP, state_at(t=0.1 * k), 0.1 * k, None, goal, who).zone == SLOWDOWN for k in range(60))


def test_a_circling_crawl_ends_in_a_stop_not_a_timeout(tmp_path, registry):
    """The into-walls planner turning on a 0.4 m circle: every setpoint's path leaves the view
    (slowed, source 'unseen'), the vehicle never gets nearer the goal; with the crawl watch the
    episode ends stopped (no recoveries configured) long before its time limit, without it it
    times out."""
    register(registry)
    planner = {"type": "into-walls", "speed_m_s": 0.4, "yaw_rate_rad_s": 1.0}
    common = dict(seed=2, planner=planner, goal_m=[3.0, 0.0, 0.4], max_time_s=20.0, drift=False, artifacts=False,
                  world={"length_m": 12.0, "width_m": 6.0})  # walls 3 m away: only the unseen turns slow it
    # slowdown_scale 0.5 (the default before 2026-12-22): at 0.75 this circle on seed 2 meets a
    # depth conflict and the stop zone ends it first, which is safe but not the crawl watch's case.
    # One fresh plan after a short hover (the defaults before 2026-12-22's 3 after 1.5 s): each
    # crawl stop of the spell counts, and the 20 s limit is sized for two windows of 4 s.
    slow = {"slowdown_scale": 0.5, "slowdown_profile": "constant", "fresh_plans": 1, "hover_s": 0.5}
    summary, _ = fly(tmp_path, registry, wall_episode("straight-hallway", monitor={"crawl_s": 4.0, **slow}, **common))
    assert summary["collisions"] == 0 and summary["outcome"] == "stopped", summary["reason"]
    assert summary["stop_code"] == "collision_monitor" and "slowed for" in summary["reason"], summary["reason"]
    assert summary["collision_monitor"]["by_source"].get("crawl", 0) >= 1
    off, _ = fly(tmp_path, registry, wall_episode("straight-hallway", monitor={"crawl_s": None, **slow}, **common),
                 name="off")
    assert off["collisions"] == 0 and off["outcome"] == "timeout", off["reason"]
