"""Whole `mononav run` episodes on the MAVLink vehicle against the stand-in (real MAVLink 2 over
127.0.0.1): configs/mavlink.yaml with the default planner on the sim-rendered camera, and the
endings every vehicle must keep (a failsafe mid-run, a plugin failure, SIGTERM): hovering,
then landed by the autopilot, everything recorded saved."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from mononav_core.config import load_config, resolve_config  # noqa: E402
from mononav_core.interfaces import DepthEstimator  # noqa: E402
from mononav_core.plugins import PluginRegistry  # noqa: E402
from mononav_core.runner import execute_run  # noqa: E402
from mononav_core.types import DepthImage  # noqa: E402

from reliability_helpers import check_safe_ending, csv_rows, start_cli, wait_for  # noqa: E402
from test_mavlink_helpers import fast_params, running_standin, wait_until  # noqa: E402

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "mavlink.yaml"
# A shorter hallway without the box, so the episode lasts seconds; everything else as shipped.
SHORT = ["vehicle.sim_camera.world.length_m=4.0", "vehicle.sim_camera.world.obstacles=[]", "run.max_time_s=30",
         "vehicle.takeoff_hold_s=0.2"]


def with_time_limit(sets: list, seconds: float) -> list:
    """SHORT with another run.max_time_s (--set refuses a key given twice)."""
    return [o for o in sets if not o.startswith("run.max_time_s=")] + [f"run.max_time_s={seconds}"]
# The wall-clock watchdogs a shared, loaded CI machine trips without any fault (the pipelined fused
# depth older than 2 s at load ~13 on 2 cores; a starved telemetry or camera thread), widened where
# a test is about something else; each is tested on its own (test_mavlink_safety.py, the loop's tests).
SLACK = ["run.frame_timeout_s=null", "vehicle.state_timeout_s=2.0", "vehicle.camera_timeout_s=3.0"]


def _events(run: Path) -> list[dict]:
    return json.loads((run / "mavlink_events.json").read_text())["events"]


@pytest.mark.slow
def test_configs_mavlink_yaml_flies_the_default_pipeline_to_the_goal(tmp_path):
    """PX4 flavour here; the combination test flies the ArduPilot one."""
    registry = PluginRegistry()
    config = load_config(CONFIG, registry, with_time_limit(SHORT, 60) + SLACK + ["vehicle.standin.flavour=px4"])
    assert config.components["planner"].name == "horizon", "the default planner"
    run = tmp_path / "run"
    summary, _ = execute_run(config, registry, output_dir=run, load_installed_hooks=False)
    assert summary["outcome"] == "goal_reached", summary["reason"]
    # How many frames the pipelined depth fuses, and how many replans the 4 m hallway takes, depend
    # on the machine's load (down to 9 frames, or 1 replan, at load ~12 on 2 cores; ~20 and 2-3 on a quiet
    # one): only what the episode guarantees is asserted.
    assert summary["collisions"] == 0 and summary["replans"] >= 1 and summary["frames"] >= 2
    check_safe_ending(run, summary)
    kinds = [e["event"] for e in _events(run)]
    assert kinds[:2] == ["standin", "connected"] and "takeoff" in kinds and kinds[-1] == "landed", kinds
    # Frames were recorded at the flight height, moving along the hallway towards the goal.
    frames = csv_rows(run / "frames.csv")
    goal_x = summary["goal_world_m"][0]
    assert goal_x > 2.0, "the goal lies down the hallway, ahead of the takeoff heading"
    assert float(frames[-1]["x_m"]) > float(frames[0]["x_m"]) and abs(float(frames[-1]["z_m"]) - 0.4) < 0.1


@pytest.mark.slow
def test_dry_run_of_configs_mavlink_yaml_sends_nothing_that_moves_motors(tmp_path):
    """`fly: false` through the whole loop (the stand-in run apart, so its wire can be read): the
    pipeline runs on the vehicle standing on the ground, the planner's setpoints are checked and
    recorded, and the autopilot receives only our HEARTBEAT and stream requests."""
    from mononav_vehicles.mavlink.standin import CMD_SET_MESSAGE_INTERVAL

    registry = PluginRegistry()
    with running_standin("px4") as standin:
        sets = with_time_limit(SHORT, 3) + ["vehicle.fly=false", "vehicle.standin=null",
                                             f"vehicle.connection={standin.connection_for_vehicle}",
                                             "run.blind_frames_max=null", *SLACK]
        config = load_config(CONFIG, registry, sets)
        run = tmp_path / "run"
        summary, _ = execute_run(config, registry, output_dir=run, load_installed_hooks=False)
        kinds = {r.type for r in standin.received}
        commands = {c.fields["command"] for c in standin.commands()}
        assert not standin.armed and standin.on_ground and standin.mode == "POSCTL"
    assert summary["outcome"] == "timeout", summary["reason"]
    assert summary["frames"] >= 3 and summary["replans"] >= 1
    check_safe_ending(run, summary)
    assert kinds <= {"HEARTBEAT", "COMMAND_LONG"}, kinds
    assert commands == {CMD_SET_MESSAGE_INTERVAL}, commands
    record = json.loads((run / "mavlink_events.json").read_text())
    assert record["setpoints_sent"] == 0
    assert not {"armed", "takeoff", "landed"} & {e["event"] for e in record["events"]}, record["events"]
    flown = [r for r in csv_rows(run / "steps.csv") if r["event"] not in ("hover", "land")]
    assert flown and all(abs(float(r["z_m"])) < 0.05 for r in flown), "on the ground all along"


class _Depth(DepthEstimator):
    """Everything 4 m away; at frame ``act_at`` it calls ``act`` (a fault in the world or a crash)."""

    act_at = 3
    act = None

    def estimate(self, view, history=()):
        if view.frame_index == self.act_at and type(self).act is not None:
            type(self).act()
        return DepthImage(np.full(view.camera.shape, 4.0, np.float32), view.camera)


def _episode(tmp_path, standin, act):
    registry = PluginRegistry()
    depth = type("ActingDepth", (_Depth,), {"act": staticmethod(act)})
    registry.register("depth", "acting", depth)
    data = {
        "vehicle": {"type": "mavlink", **fast_params(standin.connection_for_vehicle, height_m=0.4, state_timeout_s=2.0,
                                                     camera_timeout_s=3.0)},  # SLACK
        "depth": {"type": "acting"},
        "map": {"type": "occupancy"},
        "planner": {"type": "primitives", "height_m": 0.4},
        "run": {"goal_m": [8.0, 0.0, 0.4], "warm_start_plans": 1, "max_time_s": 20.0, "hover_before_land_s": 0.1,
                "frame_timeout_s": None},
    }
    config = resolve_config(data, registry, source="<mavlink-episode>", config_dir=tmp_path)
    run = tmp_path / "run"
    summary, _ = execute_run(config, registry, output_dir=run, load_installed_hooks=False)
    return summary, run


@pytest.mark.slow
def test_telemetry_loss_mid_run_lands_and_saves(tmp_path):
    with running_standin("ardupilot") as standin:
        summary, run = _episode(tmp_path, standin, standin.silence)
        assert wait_until(lambda: standin.on_ground and not standin.armed, 10.0), standin.events
    assert summary["outcome"] == "stopped" and summary["reason"].startswith("link lost:"), summary["reason"]
    check_safe_ending(run, summary)
    assert standin.mode == "LAND", "our land command reached the autopilot over the half-dead link"
    assert any(e["event"] == "link_lost" for e in _events(run))


@pytest.mark.slow
def test_plugin_failure_mid_run_lands_and_saves(tmp_path):
    def crash():
        raise RuntimeError("depth network crashed")

    with running_standin("px4") as standin:
        summary, run = _episode(tmp_path, standin, crash)
        assert standin.on_ground and not standin.armed, standin.events
    assert summary["outcome"] == "error" and "depth network crashed" in summary["reason"]
    check_safe_ending(run, summary)
    assert _events(run)[-1]["event"] == "landed"


@pytest.mark.slow
def test_pilot_mode_switch_mid_run_is_recorded_and_never_fought(tmp_path):
    """The whole loop respects the override: after the switch MonoNav sends no setpoint and no
    command (its ending's hover and land included), the run ends 'stopped' saying so, and the
    pilot keeps the aircraft, armed and flying in LOITER."""
    switched = []

    def switch():
        switched.append(standin.time_s())
        standin.pilot_mode("LOITER")

    with running_standin("ardupilot") as standin:
        summary, run = _episode(tmp_path, standin, switch)
        assert standin.mode == "LOITER" and standin.armed and not standin.on_ground, standin.events
        after = [r for r in standin.received if r.time_s - standin._t0 >= switched[0] and r.type != "HEARTBEAT"]
    assert summary["outcome"] == "stopped" and summary["reason"].startswith("manual override:"), summary["reason"]
    assert "LOITER" in summary["reason"]
    check_safe_ending(run, summary)
    events = _events(run)
    overrides = [e for e in events if e["event"] == "manual_override"]
    assert len(overrides) == 1
    assert events[-1]["event"] == "land" and "not commanded" in events[-1]["message"], events[-1]
    # From the switch on: no command at all; setpoints only until the vehicle saw the switch
    # (its next HEARTBEAT), stamped on the vehicle clock as the override event is.
    assert not [r for r in after if r.type == "COMMAND_LONG"], [r.fields for r in after if r.type == "COMMAND_LONG"]
    seen_ms = overrides[0]["time_s"] * 1000 + 1
    late = [r.fields["time_boot_ms"] for r in after if r.type == "SET_POSITION_TARGET_LOCAL_NED"
            and r.fields["time_boot_ms"] > seen_ms]
    assert not late, (late, seen_ms)
    assert {r.type for r in after} <= {"SET_POSITION_TARGET_LOCAL_NED"}, {r.type for r in after}


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, words", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "Ctrl-C")])
def test_signal_lands_and_saves(tmp_path, sig, code, words):
    """SIGTERM, and Ctrl-C (SIGINT, as the terminal sends it). The whole hallway, and the
    wall-clock watchdogs widened (SLACK), so that the signal is what ends the run."""
    out = tmp_path / "out"
    quiet = ["vehicle.sim_camera.world.obstacles=[]", "vehicle.takeoff_hold_s=0.2", "run.max_time_s=120",
             "run.blind_frames_max=null", *SLACK]
    sets = [a for s in quiet for a in ("--set", s)]
    proc = start_cli("run", CONFIG, "--output", out, *sets)
    try:
        wait_for(lambda: (out / "steps.csv").exists() and len(csv_rows(out / "steps.csv")) >= 3, 60.0, proc)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert "Traceback" not in err, err
    saved = check_safe_ending(out)
    assert saved["outcome"] == "interrupted" and words in saved["reason"], saved["reason"]
    assert _events(out)[-1]["event"] == "landed", "the autopilot touched down and disarmed before the process ended"
