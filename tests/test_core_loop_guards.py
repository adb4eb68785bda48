"""The loop's own guards and recoveries, with the toy third-party components and small in-test
plugins: every setpoint validated, watchdogs, hook failures named, plugin sys.exit, signals."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
from pydantic import Field

from core_helpers import TOY_SITE, write_toy_config
from mononav_core.config import load_config
from mononav_core.hooks import hookimpl
from mononav_core.interfaces import DepthEstimator, Params, Recovery
from mononav_core.runner import execute_run
from mononav_core.types import DepthImage, Plan, Setpoint, Stop, StopCode


def fly(tmp_path, registry, overrides=(), output=True, extra_plugins=(), **sections):
    cfg = load_config(write_toy_config(tmp_path, **sections), registry, list(overrides))
    return execute_run(cfg, registry, tmp_path / "run" if output else None, extra_plugins=extra_plugins)


def bad_planner(registry, name, mutate):
    """A toy straight planner whose planned setpoints pass through ``mutate``."""
    base = registry.load("planners", "toy-straight")

    class Bad(base):
        def plan(self, state, goal, map):
            plan = super().plan(state, goal, map)
            if isinstance(plan, Stop):
                return plan
            return replace(plan, setpoints=tuple(mutate(s) for s in plan.setpoints))

    registry.register("planners", name, Bad)


@pytest.mark.parametrize("name, mutate, words", [
    ("nan-vx", lambda s: replace(s, vx_m_s=float("nan")), "vx_m_s is not finite"),
    ("inf-yaw", lambda s: replace(s, yaw_rate_rad_s=float("inf")), "yaw_rate_rad_s is not finite"),
    ("zero-duration", lambda s: replace(s, duration_s=0.0), "duration_s must be > 0"),
    ("too-fast", lambda s: replace(s, vx_m_s=9.0), "outside the vehicle's limits: speed"),
])
def test_unflyable_setpoints_never_reach_the_vehicle(tmp_path, registry, name, mutate, words):
    bad_planner(registry, name, mutate)
    applied = []
    vehicle_cls = registry.load("vehicles", "toy-corridor")

    class Recording(vehicle_cls):
        def apply(self, setpoint):
            applied.append(setpoint)
            return super().apply(setpoint)

    registry.register("vehicles", "recording-corridor", Recording)
    summary, run = fly(tmp_path, registry, vehicle={"type": "recording-corridor"}, planner={"type": name})
    assert summary["outcome"] == "error" and summary["stop_code"] == "invalid_setpoint"
    assert words in summary["reason"] and repr(name) in summary["reason"]
    # Only the warm-start straight plan (valid) was flown; the planner's first setpoint was refused.
    assert all(np.isfinite([s.vx_m_s, s.yaw_rate_rad_s]).all() and s.duration_s > 0 and s.vx_m_s <= 1.5 for s in applied)
    assert summary["landing"] == {"hovered": True, "landed": True, "error": None}
    assert run.components.vehicle.landed


def test_clamp_mode_flies_bounded_setpoints_and_counts_them(tmp_path, registry):
    bad_planner(registry, "too-fast", lambda s: replace(s, vx_m_s=9.0))
    summary, _ = fly(tmp_path, registry, planner={"type": "too-fast"}, run={"setpoint_limits": "clamp", "max_time_s": 3})
    assert summary["outcome"] in ("timeout", "goal_reached", "stopped")
    assert summary["setpoints"]["clamped"] > 0
    with open(tmp_path / "run" / "steps.csv") as f:
        speeds = [float(r["vx_m_s"]) for r in csv.DictReader(f)]
    assert max(speeds) <= 1.5 + 1e-9


class BlindParams(Params):
    after_frame: int = Field(2, ge=0)


class BlindDepth(DepthEstimator):
    """Valid depth for the first frames, then 'no estimate' everywhere (a dead network)."""

    Params = BlindParams
    requires = frozenset({"ground_truth"})

    def estimate(self, view, history=()):
        if view.frame_index >= self.params.after_frame:
            return DepthImage.invalid(view.camera)
        return DepthImage(view.ground_truth_depth_m.copy(), view.camera)


def test_blind_flight_watchdog_stops_and_lands(tmp_path, registry):
    registry.register("depth", "blind", BlindDepth)
    summary, run = fly(tmp_path, registry, depth={"type": "blind"}, run={"blind_frames_max": 4})
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "blind_flight"
    assert "4 frames in a row" in summary["reason"]
    assert summary["depth_quality"]["blind_frames"] == 4 and summary["frames"] == 6
    assert run.components.vehicle.landed


def test_inf_and_negative_depth_are_counted(tmp_path, registry):
    class Spiky(DepthEstimator):
        requires = frozenset({"ground_truth"})

        def estimate(self, view, history=()):
            d = view.ground_truth_depth_m.copy()
            d[0, :3] = np.inf
            d[1, :2] = -1.0
            return DepthImage(d, view.camera)

    registry.register("depth", "spiky", Spiky)
    summary, _ = fly(tmp_path, registry, depth={"type": "spiky"}, run={"max_time_s": 3})
    q = summary["depth_quality"]
    assert q["inf_pixels"] == 3 * summary["frames"] and q["negative_pixels"] == 2 * summary["frames"]
    assert q["frames_with_inf_or_negative"] == summary["frames"]


def test_frozen_clock_stops(tmp_path, registry):
    vehicle_cls = registry.load("vehicles", "toy-corridor")

    class Frozen(vehicle_cls):
        def clock_s(self):
            return 0.0 if getattr(self, "_steps", 0) > 3 else self._t

    registry.register("vehicles", "frozen", Frozen)
    summary, run = fly(tmp_path, registry, vehicle={"type": "frozen"}, run={"frozen_clock_steps": 5, "frame_timeout_s": None})
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "frozen_clock"
    assert run.components.vehicle.landed


def test_camera_stall_stops_by_frame_timeout(tmp_path, registry):
    vehicle_cls = registry.load("vehicles", "toy-corridor")

    class Stalled(vehicle_cls):
        def observe(self):
            obs = super().observe()
            return replace(obs, frame=None, ground_truth=None) if self._t > 1.0 else obs

    registry.register("vehicles", "stalled", Stalled)
    summary, _ = fly(tmp_path, registry, vehicle={"type": "stalled"}, run={"frame_timeout_s": 1.5})
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "blind_flight"
    assert "no camera frame" in summary["reason"]


class NudgeParams(Params):
    max_attempts: int = Field(2, ge=1)


class BackUp(Recovery):
    """Test recovery: back up 0.3 m along the flown path, at most ``max_attempts`` times."""

    Params = NudgeParams

    def attempt(self, request):
        if request.attempt >= self.params.max_attempts:
            return None
        s = request.state
        sp = tuple(Setpoint(-0.3, 0.0, 0.0, s.height_m, 0.1) for _ in range(10))
        back = s.position_m - 0.3 * s.T_world_body[:3, 0]
        return Plan(sp, np.stack([s.position_m, back]))


class Never(Recovery):
    def attempt(self, request):
        return None


def test_recoveries_are_tried_in_order_then_the_run_lands(tmp_path, registry):
    registry.register("recoveries", "back-up", BackUp)
    registry.register("recoveries", "never", Never)
    summary, run = fly(tmp_path, registry, planner={"lookahead_m": 3.0, "min_clearance_m": 0.5},
                       run={"goal_m": [20, 0, 0.5], "max_time_s": 60},
                       recoveries=[{"type": "never"}, {"type": "back-up", "max_attempts": 2}])
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "recoveries_exhausted"
    assert summary["recoveries"] == {"back-up": 2}
    assert [r["recovery"] for r in summary["recovery_log"]] == ["back-up", "back-up"]
    assert "obstacle ahead" in summary["reason"] and "recoveries tried: back-up x2" in summary["reason"]
    assert summary["plugins"]["recoveries"] == ["never", "back-up"]
    with open(tmp_path / "run" / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert sum(float(r["vx_m_s"]) < 0 for r in rows) == 20  # both recoveries flown in full
    assert run.components.vehicle.landed


def test_without_recoveries_the_planner_stop_code_is_the_runs(tmp_path, registry):
    base = registry.load("planners", "toy-straight")

    class Coded(base):
        def plan(self, state, goal, map):
            result = super().plan(state, goal, map)
            return Stop(result.reason, code=StopCode.NO_VALID_PATH) if isinstance(result, Stop) else result

    registry.register("planners", "coded", Coded)
    summary, _ = fly(tmp_path, registry, planner={"type": "coded", "lookahead_m": 3.0, "min_clearance_m": 0.5},
                     run={"goal_m": [20, 0, 0.5], "max_time_s": 60})
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "no_valid_path"


def test_recoveries_config_errors_are_one_line(tmp_path, registry):
    from mononav_core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"recoveries\[0\]\.type: unknown recoveries plugin 'bak-up'"):
        registry.register("recoveries", "back-up", BackUp)
        load_config(write_toy_config(tmp_path, recoveries=[{"type": "bak-up"}]), registry)
    with pytest.raises(ConfigError, match=r"recoveries: expected a list"):
        load_config(write_toy_config(tmp_path, recoveries={"type": "back-up"}), registry)


class FailingFrameHook:
    @hookimpl
    def mononav_frame_processed(self, run, record):
        if record.observation.frame.index == 3:
            raise ValueError("viewer lost its socket")


class FailingEndHook:
    @hookimpl
    def mononav_run_end(self, run, summary):
        raise RuntimeError("uploader down")


def test_a_hook_failure_is_named_and_the_run_is_saved(tmp_path, registry):
    summary, run = fly(tmp_path, registry, extra_plugins=[FailingFrameHook()])
    assert summary["outcome"] == "error"
    assert "hook plugin 'extra-0' in mononav_frame_processed failed on frame 3: ValueError" in summary["reason"]
    assert summary["failure"] == {"kind": "hook", "name": "extra-0", "frame": 3}
    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert on_disk["outcome"] == "error" and run.components.vehicle.landed


def test_a_run_end_hook_failure_does_not_skip_the_recorder(tmp_path, registry):
    summary, _ = fly(tmp_path, registry, extra_plugins=[FailingEndHook()])
    assert summary["outcome"] == "goal_reached"
    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert on_disk["outcome"] == "goal_reached"
    assert any("uploader down" in e for e in on_disk["hook_errors"])
    assert (tmp_path / "run" / "map.ply").exists()


def test_a_plugin_sys_exit_still_lands_and_saves(tmp_path, registry):
    base = registry.load("planners", "toy-straight")

    class Exits(base):
        def plan(self, state, goal, map):
            sys.exit(3)

    registry.register("planners", "exits", Exits)
    summary, run = fly(tmp_path, registry, planner={"type": "exits"})
    assert summary["outcome"] == "error" and "planner plugin 'exits' on frame 4 called sys.exit(3)" in summary["reason"]
    assert run.components.vehicle.landed
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["outcome"] == "error"


def test_views_that_see_nothing_are_a_config_error(tmp_path, registry):
    from mononav_core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"retarget.views_yaw_deg\[1\]: the view at yaw 180"):
        fly(tmp_path, registry, retarget={"views_yaw_deg": [0, 180]})


SLOW_HOOK = '''
import os, time
from mononav_core.hooks import hookimpl

def _hold(cue):
    """Tell the test where the run is (write ``cue``), then wait here until the test has sent its
    signals (it writes ``cue``.go): the moment is an ordering, not a race against the scheduler."""
    open(cue, "w").close()
    for _ in range(12000):  # 120 s, only a deadlock breaker
        if os.path.exists(cue + ".go"):
            return
        time.sleep(0.01)

@hookimpl
def mononav_step(run, record):
    if record.step == 5 and record.phase == "flight":
        _hold(os.environ["MONONAV_TEST_READY"])

@hookimpl
def mononav_run_end(run, summary):
    if os.environ.get("MONONAV_TEST_SLOW_END"):
        _hold(os.environ["MONONAV_TEST_READY"] + ".end")
'''


def _start_run(tmp_path, slow_end=False):
    """`mononav run` on the toy corridor in a subprocess with a slow hook plugin (file-based
    entry point), returning (process, ready-file path)."""
    site = tmp_path / "site"
    (site / "slowhook-0.1.dist-info").mkdir(parents=True)
    (site / "slowhook.py").write_text(SLOW_HOOK)
    (site / "slowhook-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: slowhook\nVersion: 0.1\n")
    (site / "slowhook-0.1.dist-info" / "entry_points.txt").write_text("[mononav.hooks]\nslowhook = slowhook\n")
    config = write_toy_config(tmp_path, run={"max_time_s": 60, "goal_m": [11, 0, 0.5]}, output={"progress": False})
    ready = tmp_path / "ready"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(TOY_SITE), os.environ.get("PYTHONPATH", "")]),
               MONONAV_TEST_READY=str(ready))
    if slow_end:
        env["MONONAV_TEST_SLOW_END"] = "1"
    proc = subprocess.Popen([sys.executable, "-m", "mononav_core.cli", "run", str(config), "--output", str(tmp_path / "run")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return proc, ready


def _wait_for(path, proc, timeout_s=120):
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout_s, "the run never got going"  # a deadlock breaker
        time.sleep(0.02)


def _release(path):
    """Let the hook that wrote ``path`` go on (after the test's signals were sent)."""
    path.with_name(path.name + ".go").touch()


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_signals_mid_flight_land_and_save(tmp_path, sig, status):
    proc, ready = _start_run(tmp_path)
    _wait_for(ready, proc)  # the hook holds the run at step 5 of the flight
    proc.send_signal(sig)
    _release(ready)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["outcome"] == "interrupted"
    assert summary["landing"]["landed"] and summary["landing"]["hovered"]
    with open(tmp_path / "run" / "steps.csv") as f:
        assert [r["event"] for r in csv.DictReader(f)][-2:] == ["hover", "land"]
    assert "Traceback" not in err


def test_a_second_signal_while_saving_does_not_lose_the_summary(tmp_path):
    proc, ready = _start_run(tmp_path, slow_end=True)
    _wait_for(ready, proc)
    proc.send_signal(signal.SIGINT)
    _release(ready)
    _wait_for(tmp_path / "ready.end", proc)  # the run-end hook holds the saving phase
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGTERM)
    _release(tmp_path / "ready.end")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "finishing that first" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["landing"]["landed"]
    assert (tmp_path / "run" / "map.ply").exists()


def test_warm_start_plans_must_clear_what_is_already_mapped(tmp_path, registry):
    # A wall 1.2 m ahead: three blind 0.5 m warm-start plans would fly into it (the paper flies them unchecked).
    # The collision monitor, which would stop them first, is off: this is the warm start's own check.
    summary, run = fly(tmp_path, registry, vehicle={"end_x_m": 1.2}, planner={"min_clearance_m": 0.3},
                       run={"warm_start_plans": 3, "goal_m": [5, 0, 0.5], "collision_monitor": "off"})
    assert summary["outcome"] == "stopped" and summary["collisions"] == 0
    assert summary["warm_start_cut_at_replan"] == 1  # the second straight plan was refused, the planner stopped
    assert summary["min_true_clearance_m"] >= 0.3 - 0.06


class Lunge(Recovery):
    """A careless recovery: straight ahead into whatever blocked the planner."""

    def attempt(self, request):
        s = request.state
        ahead = s.position_m + 5.0 * s.T_world_body[:3, 0]
        return Plan(tuple(Setpoint(0.5, 0.0, 0.0, s.height_m, 0.1) for _ in range(100)), np.stack([s.position_m, ahead]))


def test_the_core_refuses_a_recovery_whose_path_comes_too_close(tmp_path, registry):
    registry.register("recoveries", "lunge", Lunge)
    summary, run = fly(tmp_path, registry, planner={"lookahead_m": 3.0, "min_clearance_m": 0.5},
                       run={"goal_m": [20, 0, 0.5], "max_time_s": 60}, recoveries=[{"type": "lunge"}])
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "recoveries_exhausted"
    assert summary["recoveries"] == {} and "comes closer than" in summary["recovery_log"][0]["rejected"]
    assert summary["collisions"] == 0


def test_run_output_folder_is_refused_unless_overwrite(tmp_path):
    from core_helpers import run_cli

    config = write_toy_config(tmp_path)
    out = tmp_path / "out"
    assert run_cli("run", config, "--output", out).returncode == 0
    again = run_cli("run", config, "--output", out)
    assert again.returncode == 2 and "pass --overwrite" in again.stderr and "Traceback" not in again.stderr
    replaced = run_cli("run", config, "--output", out, "--overwrite")
    assert replaced.returncode == 0, replaced.stderr
    assert json.loads((out / "summary.json").read_text())["outcome"] == "goal_reached"


def test_a_config_that_fails_to_build_leaves_no_empty_run_folder(tmp_path):
    from core_helpers import run_cli

    for bad in ({"run": {"warm_start_plans": 1, "goal_m": [5, 9, 0.5]}},  # refused by the vehicle at the start
                {"planner": {"min_clearance_m": 50.0}}):  # refused while building the components
        result = run_cli("run", write_toy_config(tmp_path, **bad))
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        runs = tmp_path / "runs"
        assert not runs.exists() or not any(runs.iterdir()), list(runs.iterdir())
