"""The navigation loop with the toy third-party components: outcomes, outputs, hooks, failures."""

import csv
import json

import numpy as np
import pytest

from core_helpers import run_in_child_pytest, run_cli, write_toy_config
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.runner import execute_run


def fly(tmp_path, registry, overrides=(), output=True, signals=None, **sections):
    cfg = load_config(write_toy_config(tmp_path, **sections), registry, list(overrides))
    out = None
    if output:  # a fresh folder per flight: the recorder refuses a used one (issue 14, D16)
        out = tmp_path / "run"
        n = 1
        while out.exists():
            n += 1
            out = tmp_path / f"run-{n}"
    return execute_run(cfg, registry, out, signals=signals)


def test_goal_reached_and_summary_is_consistent(tmp_path, registry):
    summary, run = fly(tmp_path, registry)
    assert summary["outcome"] == "goal_reached"
    assert summary["collisions"] == 0
    goal = np.array(summary["goal_world_m"])
    final = np.array(summary["final_estimated_world_m"])
    assert np.linalg.norm(final - goal) <= 1.0
    # progress_to_goal is the paper's 1 - |x_T - x_g| / |x_0 - x_g| on the true positions.
    start, end = np.array(summary["start_world_m"]), np.array(summary["final_world_m"])
    expected = 1 - np.linalg.norm(end - goal) / np.linalg.norm(start - goal)
    assert summary["progress_to_goal"] == pytest.approx(expected, abs=1e-3)
    assert summary["distance_m"] == pytest.approx(np.linalg.norm(end - start), abs=0.02)
    assert summary["frames"] > 0 and summary["replans"] > 1 and summary["sim_time_s"] > 0
    assert summary["min_true_clearance_m"] == pytest.approx(1.25, abs=1e-6) and "min_clearance_m" not in summary
    assert set(summary["timings_ms"]) >= {"retarget_ms", "depth_ms", "integrate_ms", "plan_ms"}
    assert summary["map"]["occupied_cells"] > 0
    # Every hook fired as often as the loop did its work.
    # A hook's additions are kept under the summary's declared field, keyed by its plugin name.
    events = summary["extras"]["toy-counter"]["toy_hook_events"]
    assert "toy_hook_events" not in summary
    # Steps are the flown setpoints plus the safe ending's hover and land records.
    assert events == {"run_start": 1, "frame": summary["frames"], "plan": summary["replans"], "step": summary["steps"] + 2}
    assert summary["landing"] == {"hovered": True, "landed": True, "error": None}
    assert run.components.vehicle.landed and run.components.vehicle.closed >= 1


def test_run_folder_contents(tmp_path, registry):
    summary, _ = fly(tmp_path, registry)
    out = tmp_path / "run"
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["outcome"] == "goal_reached" and on_disk["frames"] == summary["frames"]
    for name in ("config.yaml", "steps.csv", "frames.csv", "top_down.png", "map.ply"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    flown = [r for r in rows if r["event"] not in ("hover", "land")]
    assert len(flown) == summary["steps"]
    assert [r["event"] for r in rows[-2:]] == ["hover", "land"]  # the landing is on disk
    assert float(flown[-1]["time_s"]) <= summary["sim_time_s"] + 1e-6
    rec = out / "recording"
    assert len(list((rec / "crazyflie-rgb-images").glob("*.jpg"))) == summary["frames"]
    assert len(list((rec / "crazyflie-poses").glob("*.pose.txt"))) == summary["frames"]
    assert (rec / "intrinsics.json").exists()


def test_same_seed_same_run(tmp_path, registry):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, _ = fly(tmp_path / "a", registry, output=False)
    b, _ = fly(tmp_path / "b", registry, output=False)
    for key in ("outcome", "final_world_m", "frames", "replans", "steps"):
        assert a[key] == b[key]


def test_collision_ends_the_episode(tmp_path, registry):
    # No clearance margin and a goal beyond the end wall: the toy planner flies into the wall (the
    # collision monitor, which would stop it, is off: test_collision_monitor_runs.py has it on).
    summary, run = fly(tmp_path, registry, planner={"min_clearance_m": 0.0},
                       run={"goal_m": [20, 0, 0.5], "max_time_s": 60, "collision_monitor": "off"})
    assert summary["outcome"] == "collision" and summary["collisions"] == 1
    assert summary["collision_point_world_m"][0] == pytest.approx(12 - 0.07, abs=0.06)
    assert run.components.vehicle.landed


def test_planner_stop_lands(tmp_path, registry):
    summary, run = fly(tmp_path, registry, planner={"lookahead_m": 3.0, "min_clearance_m": 0.5},
                       run={"goal_m": [20, 0, 0.5], "max_time_s": 60})
    assert summary["outcome"] == "stopped" and "obstacle ahead" in summary["reason"]
    assert run.components.vehicle.hovered and run.components.vehicle.landed


def test_time_and_replan_limits(tmp_path, registry):
    summary, _ = fly(tmp_path, registry, run={"max_time_s": 2.0})
    assert summary["outcome"] == "timeout" and summary["sim_time_s"] == pytest.approx(2.0, abs=0.11)
    summary, _ = fly(tmp_path, registry, run={"max_replans": 2})
    assert summary["outcome"] == "timeout" and summary["replans"] == 2


def test_no_goal_explores(tmp_path, registry):
    summary, _ = fly(tmp_path, registry, run={"goal_m": None, "max_time_s": 3.0})
    assert summary["outcome"] == "timeout" and summary["progress_to_goal"] is None


def test_plugin_failure_lands_saves_and_reports(tmp_path, registry):
    summary, run = fly(tmp_path, registry, depth={"fail_on_frame": 5})
    assert summary["outcome"] == "error"
    assert "toy-truth" in summary["error"] and "toy depth failure" in summary["error"]
    assert run.components.vehicle.landed
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["frames"] == 5 and saved["outcome"] == "error"
    assert len(list((tmp_path / "run" / "recording" / "crazyflie-rgb-images").glob("*.jpg"))) == 5


def test_cli_run_exit_status_and_one_line_error(tmp_path):
    cfg = write_toy_config(tmp_path, vehicle={"fail_after_frames": 3})
    res = run_cli("run", cfg, "--output", tmp_path / "out")
    assert res.returncode == 1
    assert res.stderr.strip().splitlines()[-1].startswith("mononav: error:") and "Traceback" not in res.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["outcome"] == "error"
    res = run_cli("run", write_toy_config(tmp_path), "--output", tmp_path / "ok")
    assert res.returncode == 0, res.stderr
    assert "outcome=goal_reached" in res.stdout and str(tmp_path / "ok") in res.stdout


def test_goal_inside_a_wall_is_a_config_error(tmp_path, registry):
    with pytest.raises(ConfigError, match="run.goal_m: goal .* outside the corridor"):
        fly(tmp_path, registry, run={"goal_m": [5, 3, 0.5]})


def test_incompatible_components_are_refused(tmp_path, registry):
    from mononav_core.interfaces import Vehicle
    from mononav_core.loop import check_compatibility

    cls = registry.load("depth", "toy-truth")

    class NoTruth(Vehicle):
        pass

    problems = check_compatibility({"vehicle": NoTruth, "depth": cls, "map": object, "planner": object})
    assert problems and "requires ground_truth" in problems[0]


def test_planner_clearance_beyond_map_range_is_refused(tmp_path, registry):
    with pytest.raises(ConfigError, match="max_clearance_m"):
        fly(tmp_path, registry, planner={"min_clearance_m": 2.0})


def test_multiple_views_are_fused_with_their_own_pose(tmp_path, registry):
    summary, run = fly(tmp_path, registry, retarget={"views_yaw_deg": [-20, 0, 20], "camera": {
        "model": "pinhole", "width": 40, "height": 30, "fx": 30.0, "fy": 30.0, "cx": 19.5, "cy": 14.5}})
    assert summary["views_per_frame"] == 3
    pts = run.components.map.occupied_points()
    # All fused points lie on the corridor walls (|y| = 1.25) or the end wall: rotated views
    # were integrated with T_world_camera @ T_camera_view.
    on_side = np.abs(np.abs(pts[:, 1]) - 1.25) < 0.15
    on_end = np.abs(pts[:, 0] - 12.0) < 0.15
    assert np.mean(on_side | on_end) > 0.98


def ctrl_c_in_this_process(tmp_path, registry):
    """test_ctrl_c_lands_and_saves's in-process flight, run by it in a child pytest process."""
    from mononav_core.signals import SignalGuard

    with SignalGuard() as signals:  # the guard `mononav run` flies under
        summary, run = fly(tmp_path, registry, signals=signals, vehicle={"interrupt_after_steps": 12})
    assert summary["outcome"] == "interrupted" and summary["steps"] == 12
    assert run.components.vehicle.landed
    assert (tmp_path / "run" / "summary.json").exists()


def test_ctrl_c_lands_and_saves(tmp_path):
    # The toy sends a real SIGINT to its own process; in a pytest-xdist worker that ended the worker
    # under load (5 crashes of this and the pipelined one in 3 loaded runs, 2026-12-22): a child pytest.
    run_in_child_pytest(__file__, "ctrl_c_in_this_process", tmp_path)
    (tmp_path / "cli").mkdir()
    res = run_cli("run", write_toy_config(tmp_path / "cli", vehicle={"interrupt_after_steps": 5}), "--output", tmp_path / "int")
    assert res.returncode == 130
    assert json.loads((tmp_path / "int" / "summary.json").read_text())["outcome"] == "interrupted"


def test_no_planning_while_a_human_holds_the_vehicle(tmp_path, registry):
    held, _ = fly(tmp_path, registry, vehicle={"manual_until_s": 3.0}, run={"warm_start_plans": 2})
    free, _ = fly(tmp_path, registry, run={"warm_start_plans": 2})
    assert held["outcome"] == free["outcome"] == "goal_reached"
    # The same plans are flown once autonomy starts; the held seconds only added frames.
    assert held["replans"] == free["replans"]
    assert held["frames"] > free["frames"] and held["sim_time_s"] == pytest.approx(free["sim_time_s"] + 3.0, abs=0.11)


def test_warm_start_needs_a_straight_plan(tmp_path, registry):
    from mononav_core.interfaces import Planner
    from mononav_core.types import Stop

    class OnlyStops(Planner):
        def plan(self, state, goal_world_m, map):
            return Stop("never moves")

    registry.register("planners", "only-stops", OnlyStops)
    with pytest.raises(ConfigError, match="run.warm_start_plans: planner 'only-stops' has no straight plan"):
        fly(tmp_path, registry, planner={"type": "only-stops"}, run={"warm_start_plans": 1})
    summary, _ = fly(tmp_path, registry, planner={"type": "only-stops"}, run={"warm_start_plans": 0})
    assert summary["outcome"] == "stopped" and "never moves" in summary["reason"]
