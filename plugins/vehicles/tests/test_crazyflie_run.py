"""A whole `mononav run` episode on the Crazyflie vehicle over the fake radio, with a slow depth plugin."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")

from mononav_core.config import resolve_config  # noqa: E402
from mononav_core.frames import T_world_camera_to_mononav_pose  # noqa: E402
from mononav_core.interfaces import DepthEstimator  # noqa: E402
from mononav_core.plugins import PluginRegistry  # noqa: E402
from mononav_core.runner import execute_run  # noqa: E402
from mononav_core.types import DepthImage  # noqa: E402




import crazyflie_test_support as support  # noqa: E402


class SlowFarDepth(DepthEstimator):
    """Everything 4 m away, after 0.3 s of 'inference' (a CPU depth network is slower still).
    ``busy``: the (start, end) of every estimate, on the host's monotonic clock."""

    busy: list[tuple[float, float]] = []

    def estimate(self, view, history=()):
        start_s = time.monotonic()
        time.sleep(0.3)
        SlowFarDepth.busy.append((start_s, time.monotonic()))
        return DepthImage(np.full(view.camera.shape, 4.0, np.float32), view.camera)


def test_run_episode_records_the_flight_and_keeps_streaming(tmp_path):
    fw = support.fake.FakeFirmware(name="episode")
    support.fake.register(fw)
    try:
        registry = PluginRegistry()
        registry.register("depth", "slow-far", SlowFarDepth)
        data = {
            "vehicle": {"type": "crazyflie", **support.fast_params(tmp_path, fw.uri, height_m=0.5)},
            "depth": {"type": "slow-far"},
            "map": {"type": "occupancy"},
            "planner": {"type": "primitives", "height_m": 0.5},
            "run": {"goal_m": [5.0, 0.0, 0.5], "warm_start_plans": 1, "max_time_s": 2.0, "hover_before_land_s": 0.1},
        }
        config = resolve_config(data, registry, source="<crazyflie-episode>", config_dir=tmp_path)
        SlowFarDepth.busy.clear()
        summary, _ = execute_run(config, registry, output_dir=tmp_path / "run", load_installed_hooks=False)
    finally:
        support.fake.unregister(fw)
    assert summary["outcome"] == "timeout", summary["reason"]
    assert summary["distance_m"] > 0.3, "the planner's setpoints were flown"
    # The commander never paused for the 0.3 s depth estimates: setpoints reached the fake
    # during every one of them (how evenly spaced is the scheduler's business, not the code's).
    assert len(fw.packets("stop")) == 1, "landed and stopped the motors"
    in_flight = [(a, b) for a, b in SlowFarDepth.busy if b < fw.packets("stop")[0].time_s]
    assert in_flight, "the depth plugin ran during the flight"
    for start_s, end_s in in_flight:
        assert any(start_s < r.time_s < end_s for r in fw.packets("hover")), \
            f"setpoint stream stalled during the estimate {start_s:.3f}-{end_s:.3f} s"
    # The run folder holds the MonoNav dataset layout with the frames' poses.
    run = tmp_path / "run"
    assert json.loads((run / "summary.json").read_text())["plugins"]["vehicle"] == "crazyflie"
    poses = sorted((run / "recording" / "crazyflie-poses").glob("*.pose.txt"))
    images = sorted((run / "recording" / "crazyflie-rgb-images").glob("*.jpg"))
    assert len(poses) == len(images) == summary["frames"] >= 3
    last = np.loadtxt(poses[-1])
    T_world_camera = np.linalg.inv(T_world_camera_to_mononav_pose(np.eye(4))) @ last
    assert T_world_camera[2, 3] == pytest.approx(0.5, abs=0.05), "frames recorded at the flight height"
    assert T_world_camera[0, 3] > 0.1, "and moving forward"
