"""One whole episode: with exact depth, ``horizon`` (default clearance 0.5 m) with the default
recoveries turns into the arm of a T-intersection and reaches the goal there, which the paper's
single-step fan never did. The inside of the turn is unobserved until the vehicle scans it, and
``horizon`` does not fly within the margin of unobserved space, so the scan is part of the turn."""

from __future__ import annotations

import pytest

from mononav_core.config import resolve_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run


@pytest.mark.slow
def test_exact_depth_t_intersection_reaches_the_goal(tmp_path):
    registry = PluginRegistry()
    data = {
        "seed": 0,
        # A short T (3 m lead-in, 3.5 m arms): the goal is 2.25 m up the left arm, unseen at the start.
        "vehicle": {"type": "sim", "world": {"family": "t-intersection", "length_m": 3.0, "branch_length_m": 3.5}},
        "depth": {"type": "oracle", "noise": "none"},
        "map": {"type": "tsdf"},
        "planner": {"type": "horizon"},
        "recoveries": [{"type": "escape-margin"}, {"type": "yaw-scan"}, {"type": "back-off"}],
        "retarget": {"camera": "kinect-320x240"},
        "run": {"goal_m": "vehicle", "warm_start_plans": 1, "max_time_s": 60},
        "output": {"dir": str(tmp_path)},
    }
    config = resolve_config(data, registry, source="<t-intersection episode>", config_dir=tmp_path)
    summary, _ = execute_run(config, registry, None)
    assert summary["outcome"] == "goal_reached", (summary["outcome"], summary["reason"])
    assert summary["collisions"] == 0
    goal = summary["goal_world_m"]
    assert goal[1] > 1.25 + 0.5, f"the goal {goal} should lie in the left arm, past the corridor wall"
