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


def _events(run: Path) -> list[dict]:
    return json.loads((run / "mavlink_events.json").read_text())["events"]


@pytest.mark.slow
def test_configs_mavlink_yaml_flies_the_default_pipeline_to_the_goal(tmp_path):
    """PX4 flavour here; the combination test flies the ArduPilot one."""
    registry = PluginRegistry()
    config = load_config(CONFIG, registry, SHORT + ["vehicle.standin.flavour=px4"])
    assert config.components["planner"].name == "horizon", "the default planner"
    run = tmp_path / "run"
    summary, _ = execute_run(config, registry, output_dir=run, load_installed_hooks=False)
    assert summary["outcome"] == "goal_reached", summary["reason"]
    assert summary["collisions"] == 0 and summary["replans"] >= 2 and summary["frames"] >= 10
    check_safe_ending(run, summary)
    kinds = [e["event"] for e in _events(run)]
    assert kinds[:2] == ["standin", "connected"] and "takeoff" in kinds and kinds[-1] == "landed", kinds
    # Frames were recorded at the flight height, moving along the hallway.
    frames = csv_rows(run / "frames.csv")
    goal_x = summary["goal_world_m"][0]
    assert goal_x > 2.0, "the goal lies down the hallway, ahead of the takeoff heading"
    assert float(frames[-1]["x_m"]) > goal_x - 1.5 and abs(float(frames[-1]["z_m"]) - 0.4) < 0.1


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
        "vehicle": {"type": "mavlink", **fast_params(standin.connection_for_vehicle, height_m=0.4)},
        "depth": {"type": "acting"},
        "map": {"type": "occupancy"},
        "planner": {"type": "primitives", "height_m": 0.4},
        "run": {"goal_m": [8.0, 0.0, 0.4], "warm_start_plans": 1, "max_time_s": 20.0, "hover_before_land_s": 0.1},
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
def test_sigterm_lands_and_saves(tmp_path):
    out = tmp_path / "out"
    sets = [a for s in SHORT + ["run.max_time_s=60"] for a in ("--set", s)]
    proc = start_cli("run", CONFIG, "--output", out, *sets)
    try:
        wait_for(lambda: (out / "steps.csv").exists() and len(csv_rows(out / "steps.csv")) >= 3, 60.0, proc)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "Traceback" not in err, err
    saved = check_safe_ending(out)
    assert saved["outcome"] == "interrupted" and "SIGTERM" in saved["reason"]
    assert _events(out)[-1]["event"] == "landed", "the autopilot touched down and disarmed before the process ended"
