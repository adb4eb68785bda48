"""Full episodes in the simulator, each in a world built for one recovery (issue 16 item 6):
exact depth (oracle, noise none), TSDF, the paper-hardware primitives (c = 0.5 m), short worlds."""

from __future__ import annotations

import pytest
import yaml

from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

# A 4 m wide hallway blocked 5 m ahead by a box from the right wall to 0.3 m left of the axis:
# the fan of 7 primitives (+-26 deg of heading change) cannot clear the box's end with c = 0.5 m
# from where it stops, and the opening (y 0.3 .. 2.0 m) lies beside the view.
BLOCKED_FAN_WORLD = {
    "family": "straight-hallway", "width_m": 4.0, "length_m": 10.0,
    "obstacles": [{"kind": "box", "center_xy_m": [5.0, -0.85], "size_m": [0.3, 2.3, 2.5]}],
}


# The depth is exact (noise none): the collision monitor takes it as exact too (its default
# envelope is the ZoeDepth profile's, which reads a wall 1 m away as possibly 0.5 m near).
EXACT_DEPTH_MONITOR = {"depth_near_factor": 1.0, "depth_near_knee_m": 0.0}


def fly(tmp_path, world, recoveries, run=None):
    data = {
        "seed": 0,
        "vehicle": {"type": "sim", "world": world},
        "depth": {"type": "oracle", "noise": "none"},
        "map": {"type": "tsdf"},
        "planner": {"type": "primitives", "preset": "paper-hardware"},
        "recoveries": recoveries,
        "run": {"goal_m": "vehicle", "goal_tolerance_m": 1.0, "warm_start_plans": 3, "max_time_s": 45,
                "collision_monitor": EXACT_DEPTH_MONITOR, **(run or {})},
    }
    path = tmp_path / "episode.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    registry = PluginRegistry()
    summary, _ = execute_run(load_config(path, registry), registry, None, load_installed_hooks=False)
    return summary


def test_blocked_fan_is_passed_after_a_scan(tmp_path):
    without = fly(tmp_path, BLOCKED_FAN_WORLD, [])
    assert without["outcome"] == "stopped" and without["collisions"] == 0
    with_scan = fly(tmp_path, BLOCKED_FAN_WORLD, [{"type": "yaw-scan"}])
    assert with_scan["collisions"] == 0
    assert with_scan["outcome"] == "goal_reached", with_scan["reason"]
    assert with_scan["recoveries"].get("yaw-scan", 0) >= 1
    assert with_scan["progress_to_goal"] > without["progress_to_goal"] + 0.3


def test_start_inside_the_margin_escapes(tmp_path):
    # 0.4 m from the left wall (c = 0.5 m), heading 50 deg toward it: the planner's first answers
    # are start_occupied; escape-margin moves out, then the vehicle goes on to the goal. The
    # collision monitor is off: it stops the planner's very first plans, made before the wall is
    # fused, toward the wall (then yaw-scan spends its scan on that stop and the episode ends
    # stopped, facing the wall after the escape); this test is about escape-margin.
    world = {"family": "straight-hallway", "length_m": 8.0, "start_xy_m": [0.0, 0.85], "start_yaw_deg": 50}
    run = {"goal_m": [5.0, 0.0, 1.0], "warm_start_plans": 0, "max_time_s": 30, "collision_monitor": "off"}
    summary = fly(tmp_path, world, [{"type": "escape-margin"}, {"type": "yaw-scan"}], run=run)
    assert summary["collisions"] == 0
    escapes = [r for r in summary["recovery_log"] if r["recovery"] == "escape-margin"]
    assert escapes and all(r["stop_code"] == "start_occupied" for r in escapes)
    assert summary["outcome"] == "goal_reached", summary["reason"]
    without = fly(tmp_path, world, [], run=run)
    assert without["outcome"] == "stopped" and without["progress_to_goal"] < 0.2


def test_dead_end_ends_stopped_after_the_recoveries(tmp_path):
    world = {"family": "dead-end", "length_m": 5.0}
    summary = fly(tmp_path, world, [{"type": "escape-margin"}, {"type": "yaw-scan"}, {"type": "back-off"}])
    assert summary["outcome"] == "stopped" and summary["collisions"] == 0
    assert summary["stop_code"] == "recoveries_exhausted"
    assert summary["recoveries"].get("yaw-scan", 0) >= 1 and summary["recoveries"].get("back-off", 0) >= 1
    assert "recoveries tried:" in summary["reason"] and "back-off" in summary["reason"]
