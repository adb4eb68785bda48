"""Watchdogs for the pose estimate (issue 24 item 4, N13 and the runtime part of N14).

Before: a frozen estimate flew on to 0.235 m true clearance; a pose jump of any size was
accepted. Now both stop the flight as blind flight does (hover, land, save), counted in
``summary.estimate_watch``.
"""

from __future__ import annotations

import pytest

from mononav_core.guards import EstimateWatch
from mononav_core.types import Setpoint
from reliability_helpers import check_safe_ending, fly, sim_config


def test_frozen_odometry_while_commanding_motion_stops_the_flight(tmp_path, registry):
    # The collision monitor off: on a frozen estimate the smeared map may make it stop first (a
    # stop, but not this watchdog's).
    fault = {"kind": "odometry_freeze", "at_s": 0.5, "duration_s": 30.0}
    run = {"max_time_s": 8, "collision_monitor": {"enabled": False}}
    summary, out = fly(tmp_path, registry, sim_config(vehicle_faults=[fault], run=run))
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "frozen_odometry", summary["reason"]
    assert summary["reason"].startswith("frozen odometry: the pose estimate has not changed for 2.")
    assert summary["estimate_watch"]["frozen_odometry_stops"] == 1
    check_safe_ending(out, summary)


def test_a_pose_jump_stops_the_flight(tmp_path, registry):
    fault = {"kind": "pose_jump", "at_s": 1.5, "offset_m": [0.0, 5.0, 0.0]}
    summary, out = fly(tmp_path, registry, sim_config(vehicle_faults=[fault]))
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "pose_jump", summary["reason"]
    assert summary["reason"].startswith("pose jump: the estimate moved ")
    assert summary["estimate_watch"]["pose_jumps"] == 1 and summary["estimate_watch"]["largest_jump_m"] >= 4.5
    check_safe_ending(out, summary)


def test_the_watch_counts_only_frozen_estimates_while_moving():
    watch = EstimateWatch(frozen_s=1.0, moving_speed_m_s=0.05, jump_m=1.0, max_speed_m_s=1.0)
    hold, move = Setpoint(0.0, 0.0, 0.0, 0.5, 0.1), Setpoint(0.5, 0.0, 0.0, 0.5, 0.1)
    assert watch.observe([0, 0, 0.5], 0.0, 0.0) is None
    for i in range(30):  # hovering on a still estimate is not frozen odometry
        watch.commanded(hold)
        assert watch.observe([0, 0, 0.5], 0.0, 0.1 * (i + 1)) is None
    t = 3.0
    for _ in range(9):  # moving on it is, after frozen_s
        watch.commanded(move)
        t += 0.1
        assert watch.observe([0, 0, 0.5], 0.0, t) is None
    watch.commanded(move)
    assert watch.observe([0, 0, 0.5], 0.0, t + 0.5).startswith("frozen odometry")


@pytest.mark.parametrize("moved, dt, jumps", [(0.5, 0.1, False), (1.3, 0.1, True), (2.5, 1.0, False), (1e12, 0.1, True)])
def test_the_jump_limit_allows_what_the_vehicle_can_fly(moved, dt, jumps):
    watch = EstimateWatch(frozen_s=None, moving_speed_m_s=0.05, jump_m=1.0, max_speed_m_s=1.0)
    watch.observe([0, 0, 0.5], 0.0, 0.0)
    reason = watch.observe([moved, 0, 0.5], 0.0, dt)
    assert (reason is not None) == jumps
