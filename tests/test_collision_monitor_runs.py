"""The collision monitor in whole simulated episodes (issue 30, item 5).

A planner written to crash (``into-walls``: straight ahead, ignoring the map; tests/monitor_helpers.py)
never collides with the monitor on, in every world family, with 5x the default odometry drift and
the video-link artifacts on; with the monitor off the same episodes collide. The artifacts act on
the images: they reach the depth through an image-based estimator; the oracle used here (ground
truth with the ZoeDepth error profile) models the failures a network makes instead, among them
near walls read several times too far. Each episode is cut short (a wall 2-5 m ahead, at most
14 s simulated, 80x60 camera).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from monitor_helpers import SHORT_WORLDS, register, wall_episode
from reliability_helpers import dataset_config, fly

FAMILIES = list(SHORT_WORLDS)
BODY_RADIUS_M = 0.07  # the simulator's collision sphere


@pytest.fixture
def monitor_registry(registry):
    register(registry)
    return registry


@pytest.mark.parametrize("family", FAMILIES)
def test_a_planner_that_flies_into_walls_never_collides_with_the_monitor_on(tmp_path, monitor_registry, family):
    summary, out = fly(tmp_path, monitor_registry, wall_episode(family, seed=3))
    assert summary["collisions"] == 0 and summary["outcome"] == "stopped", summary["reason"]
    assert summary["stop_code"] == "collision_monitor" and summary["reason"].startswith("monitor stop: collision monitor: stop zone")
    assert summary["min_true_clearance_m"] > BODY_RADIUS_M + 0.05  # the sphere's centre: 5 cm and more from the surface
    report = summary["collision_monitor"]
    assert report["enabled"] and report["stops"] >= 1 and report["checked"] > 10
    assert summary["landing"]["hovered"] and summary["landing"]["landed"]


@pytest.mark.parametrize("family", FAMILIES)
def test_with_the_monitor_off_the_same_planner_collides(tmp_path, monitor_registry, family):
    summary, _ = fly(tmp_path, monitor_registry, wall_episode(family, monitor="off", seed=3))
    assert summary["outcome"] == "collision" and summary["collisions"] == 1
    assert summary["collision_monitor"] == {"enabled": False, "why_off": "run.collision_monitor.enabled: false"}


def test_a_turning_planner_is_stopped_too(tmp_path, monitor_registry):
    planner = {"type": "into-walls", "yaw_rate_rad_s": 0.25}  # a 2 m radius arc into the left wall
    summary, _ = fly(tmp_path, monitor_registry, wall_episode("straight-hallway", seed=4, planner=planner))
    assert summary["collisions"] == 0 and summary["stop_code"] == "collision_monitor", summary["reason"]
    off, _ = fly(tmp_path, monitor_registry, wall_episode("straight-hallway", monitor=False, seed=4, planner=planner), name="off")
    assert off["outcome"] == "collision"


def test_the_monitor_never_blocks_a_clear_corridor(tmp_path, monitor_registry):
    """The straight hallway without obstacles, the goal 5 m down it (the end wall 16 m away)."""
    data = wall_episode("straight-hallway", seed=5, world={"length_m": 16.0}, goal_m=[5.5, 0.0, 0.4],
                        goal_tolerance_m=0.5, max_time_s=20.0)
    summary, out = fly(tmp_path, monitor_registry, data)
    assert summary["outcome"] == "goal_reached", summary["reason"]
    report = summary["collision_monitor"]
    assert report["enabled"] and report["checked"] > 50 and report["interventions"] == 0, report
    rows = list(csv.DictReader(open(out / "steps.csv")))
    assert all(r["monitor_zone"] == "" for r in rows)


def test_a_monitor_stop_goes_to_the_recoveries_and_is_recorded(tmp_path, monitor_registry):
    data = wall_episode("dead-end", seed=6, recoveries=[{"type": "yaw-scan"}, {"type": "back-off"}], max_time_s=30.0)
    summary, out = fly(tmp_path, monitor_registry, data)
    assert summary["collisions"] == 0, summary["reason"]
    assert summary["outcome"] in ("stopped", "timeout")
    monitor_stops = [e for e in summary["recovery_log"] if e["stop_code"] == "collision_monitor"]
    assert monitor_stops and summary["recoveries"], summary["recovery_log"]
    report = summary["collision_monitor"]
    assert report["stops"] >= 1 and report["stops"] == sum(1 for e in report["log"] if e["zone"] == "stop")
    # steps.csv: the new columns; the hover after each stop carries the stop, slowed setpoints their scale.
    rows = list(csv.DictReader(open(out / "steps.csv")))
    assert {"monitor_zone", "monitor_scale", "monitor_source", "monitor_free_m"} <= set(rows[0])
    stops = [r for r in rows if r["monitor_zone"] == "stop"]
    assert len(stops) == report["stops"] and all(float(r["vx_m_s"]) == 0.0 for r in stops)
    slowed = [r for r in rows if r["monitor_zone"] == "slowdown"]
    assert len(slowed) == report["slowdowns"]
    assert all(0 < float(r["monitor_scale"]) < 1 and r["monitor_source"] in ("depth", "map", "unseen") for r in slowed)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["collision_monitor"]["stops"] == report["stops"]


@pytest.mark.parametrize("fresh_plans", [0, 3])
def test_monitor_stops_get_fresh_plans_before_the_recoveries(tmp_path, monitor_registry, fresh_plans):
    """The first ``fresh_plans`` monitor stops of a blocked spell hover and ask the planner again;
    the next one goes to the recoveries (none here: the vehicle lands). The crashing planner asks
    for the same straight flight every time, so it is stopped fresh_plans + 1 times."""
    from monitor_helpers import IntoWallsPlanner

    monitor = {"fresh_plans": fresh_plans, "hover_s": 0.5}
    IntoWallsPlanner.told.clear()
    summary, _ = fly(tmp_path, monitor_registry, wall_episode("straight-hallway", monitor=monitor, seed=3))
    assert summary["collisions"] == 0 and summary["outcome"] == "stopped", summary["reason"]
    assert summary["stop_code"] == "collision_monitor"
    report = summary["collision_monitor"]
    assert report["stops"] == fresh_plans + 1, report["log"]
    # Each fresh plan was told which first setpoints the monitor would stop: the straight one it
    # then stopped (the verdict was right), not a yaw in place.
    assert IntoWallsPlanner.told == [(False, True)] * fresh_plans


def test_the_fresh_plans_are_not_told_when_check_fresh_plans_is_off(tmp_path, monitor_registry):
    from monitor_helpers import IntoWallsPlanner

    IntoWallsPlanner.told.clear()
    monitor = {"fresh_plans": 2, "hover_s": 0.5, "check_fresh_plans": False}
    summary, _ = fly(tmp_path, monitor_registry, wall_episode("straight-hallway", monitor=monitor, seed=3))
    assert summary["collision_monitor"]["stops"] == 3 and IntoWallsPlanner.told == []


def test_the_toy_planner_without_margin_is_stopped_before_the_wall(tmp_path, registry):
    """tests/test_core_loop.py::test_collision_ends_the_episode, with the monitor on."""
    from core_helpers import write_toy_config
    from mononav_core.config import load_config
    from mononav_core.runner import execute_run

    config = load_config(write_toy_config(tmp_path, planner={"min_clearance_m": 0.0},
                                          run={"goal_m": [20, 0, 0.5], "max_time_s": 60}), registry)
    summary, _ = execute_run(config, registry, None, load_installed_hooks=False)
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "collision_monitor"


def test_replay_turns_the_monitor_off_and_says_so(tmp_path, registry):
    from mononav_core.collision_monitor import describe_report

    summary, _ = fly(tmp_path, registry, dataset_config())
    report = summary["collision_monitor"]
    assert report == {"enabled": False, "why_off": "the vehicle ignores commands (playback)"}
    assert describe_report(report) == "collision monitor: off (the vehicle ignores commands (playback))"
    assert describe_report({"enabled": True, "stops": 1, "slowdowns": 2, "checked": 30}) == (
        "collision monitor: on (1 stops, 2 slowed setpoints of 30 checked)")
    # The run line says which depth envelope applied and where it came from.
    law = {"k": 1.9927, "near_knee_m": 2.01, "near_exponent": 0.353, "near_max_factor": 3.41, "from": "estimator"}
    assert describe_report({"enabled": True, "stops": 0, "slowdowns": 0, "checked": 5, "depth_law": law}) == (
        "collision monitor: on (0 stops, 0 slowed setpoints of 5 checked; depth envelope k 1.99, "
        "near-field knee 2.01 m from the estimator)")
