"""Pipelined depth (run.pipelined_depth) on the Crazyflie over the fake radio, with a slow depth plugin.

The depth plugin writes the index of the frame it was given into its depth values, the vehicle
keeps the pose it delivered with each frame, and the map keeps the pose each depth was fused at:
so every fusion can be checked against its own frame's pose by identity. Rates are asserted as
counts (loop cycles per depth result), not as timings.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")

from mononav_core.config import resolve_config  # noqa: E402
from mononav_core.interfaces import DepthEstimator  # noqa: E402
from mononav_core.plugins import PluginRegistry  # noqa: E402
from mononav_core.runner import execute_run  # noqa: E402
from mononav_core.types import DepthImage  # noqa: E402
from mononav_maps.occupancy import OccupancyMap  # noqa: E402
from mononav_vehicles.crazyflie import CrazyflieVehicle  # noqa: E402

import crazyflie_test_support as support  # noqa: E402

DEPTH_S = 0.4  # a CPU depth network's latency
BASE_M = 4.0
STEP_M = 1e-3  # depth = BASE_M + frame index * STEP_M: which frame a fused depth came from


def frame_of(depth_m: np.ndarray) -> int:
    values = np.unique(depth_m[np.isfinite(depth_m)])
    assert len(values) == 1, "one frame's depth is one value"
    return int(round((float(values[0]) - BASE_M) / STEP_M))


class Trace:
    """What the plugins saw, for one test."""

    def __init__(self):
        self.delivered: dict[int, np.ndarray] = {}  # frame index -> the pose the vehicle delivered
        self.fused: list[tuple[int, np.ndarray]] = []  # (frame the depth came from, pose it was fused at)
        self.depth_threads: set[str] = set()
        self.fail_at: int | None = None
        self.freeze_after: int | None = None
        self.freeze_s = 0.0
        # Set by a test: each estimate after the first returns only once the loop has flown
        # ``gate_steps`` more setpoints and the commander has sent ``gate_packets`` more hover packets
        # (so "slow depth does not slow them" is a count, not a race); the vehicle reports finished
        # after ``finish_after`` fusions (so the flight's length is a count, not a wall-clock budget).
        self.gate_steps: int | None = None
        self.gate_packets = 0
        self.finish_after: int | None = None
        self.firmware = None
        self.applied = 0
        self.flying = True
        self.changed = threading.Condition()
        self.waited: list[int] = []  # frames whose gate timed out: the loop or commander waited for depth

    def hover_packets(self) -> int:
        return len(self.firmware.packets("hover")) if self.firmware is not None else 0

    def gate(self, frame_index: int):
        if self.gate_steps is None or not self.fused:
            return
        with self.changed:
            steps, packets = self.applied + self.gate_steps, self.hover_packets() + self.gate_packets
            # The commander sends without notifying this condition: poll it (the timeout only breaks a deadlock).
            for _ in range(1200):
                if not self.flying or (self.applied >= steps and self.hover_packets() >= packets):
                    return
                self.changed.wait(0.05)
            self.waited.append(frame_index)

    def step(self):
        with self.changed:
            self.applied += 1
            self.changed.notify_all()

    def end_flight(self):
        with self.changed:
            self.flying = False
            self.changed.notify_all()


def make_registry(trace: Trace) -> PluginRegistry:
    class RecordingCrazyflie(CrazyflieVehicle):
        def observe(self):
            observation = super().observe()
            if observation.frame is not None:
                trace.delivered[observation.frame.index] = np.array(observation.frame.T_world_camera)
            return observation

        def apply(self, setpoint):
            events = super().apply(setpoint)
            trace.step()
            return events

        def finished(self):
            return super().finished() or (trace.finish_after is not None and len(trace.fused) >= trace.finish_after)

        def hover(self, *args, **kwargs):
            trace.end_flight()
            return super().hover(*args, **kwargs)

        def land(self):
            trace.end_flight()
            return super().land()

    class SlowIndexDepth(DepthEstimator):
        def estimate(self, view, history=()):
            trace.depth_threads.add(threading.current_thread().name)
            if trace.fail_at is not None and view.frame_index >= trace.fail_at:
                raise RuntimeError("depth network crashed")
            if trace.freeze_after is not None and view.frame_index > trace.freeze_after:
                time.sleep(trace.freeze_s)  # a stuck worker (it ends, so the test can see the thread go)
            time.sleep(DEPTH_S)
            trace.gate(view.frame_index)
            return DepthImage(np.full(view.camera.shape, BASE_M + view.frame_index * STEP_M, np.float32), view.camera)

    class RecordingMap(OccupancyMap):
        def integrate(self, depth, T_world_camera, color=None):
            trace.fused.append((frame_of(depth.depth_m), np.array(T_world_camera)))
            return super().integrate(depth, T_world_camera, color)

    registry = PluginRegistry()
    registry.register("vehicles", "crazyflie-recording", RecordingCrazyflie)
    registry.register("depth", "slow-index", SlowIndexDepth)
    registry.register("maps", "recording-occupancy", RecordingMap)
    return registry


def fly(tmp_path, trace: Trace, name: str, **run):
    fw = support.fake.FakeFirmware(name=name)
    trace.firmware = fw
    support.fake.register(fw)
    try:
        registry = make_registry(trace)
        data = {
            "vehicle": {"type": "crazyflie-recording", **support.fast_params(tmp_path, fw.uri, height_m=0.5)},
            "depth": {"type": "slow-index"},
            "map": {"type": "recording-occupancy"},
            "planner": {"type": "primitives", "height_m": 0.5, "setpoint_rate_hz": 20.0},
            "run": {"goal_m": [5.0, 0.0, 0.5], "warm_start_plans": 1, "max_time_s": 3.0, "hover_before_land_s": 0.1,
                    **run},
        }
        config = resolve_config(data, registry, source=f"<{name}>", config_dir=tmp_path)
        t0 = time.monotonic()
        summary, loop_run = execute_run(config, registry, output_dir=tmp_path / name, load_installed_hooks=False)
        t1 = time.monotonic()
    finally:
        support.fake.unregister(fw)
    return summary, loop_run, fw, (t0, t1)


def assert_worker_gone(summary, loop_run):
    assert summary["pipelined_depth"]["worker_ended"] is True
    assert not loop_run.depth_worker.alive
    assert not any(t.name == "mononav-depth" and t.is_alive() for t in threading.enumerate())


def assert_own_poses(trace: Trace):
    fused = [k for k, _ in trace.fused]
    assert fused == sorted(set(fused)), "each frame fused once, in order"
    for k, T_fused in trace.fused:
        assert np.array_equal(T_fused, trace.delivered[k]), f"frame {k} was fused at another frame's pose"
    # The poses differ from frame to frame (the vehicle flies), so the check above can fail.
    poses = np.array([trace.delivered[k][:3, 3] for k in fused])
    assert len({tuple(p) for p in poses}) == len(poses)


def test_slow_depth_does_not_slow_the_commander_and_frames_keep_their_poses(tmp_path):
    trace = Trace()
    trace.gate_steps, trace.gate_packets, trace.finish_after = 3, 3, 4
    summary, loop_run, fw, _ = fly(tmp_path, trace, "pipelined", max_time_s=120.0)  # run.pipelined_depth: auto
    assert summary["outcome"] == "stopped" and len(trace.fused) >= 4, summary["reason"]
    assert trace.waited == [], f"the loop or the commander waited for the depth of frames {trace.waited}"
    report = summary["pipelined_depth"]
    assert trace.depth_threads == {"mononav-depth"}, "depth ran on the worker thread only"
    fusions = report["fused"]
    assert fusions == summary["frames"] == len(trace.fused) >= 3
    assert report["dropped_frames"] > 0, "the 30 fps camera outpaces a 0.4 s estimate: older frames are dropped"
    assert_own_poses(trace)
    # The loop keeps flying while depth runs: each gated estimate spans 3 flown setpoints and 3
    # commander packets (sequentially there would be at most one setpoint per fused frame, and the
    # gates would have timed out). The commander's rate in wall time is not a test's business.
    steps = summary["steps"]
    assert steps >= 3 * (fusions - 1) >= 2 * fusions, f"{steps} setpoints for {fusions} depth results"
    # Frames.csv lists each fusion with the frame index it used.
    rows = (tmp_path / "pipelined" / "frames.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == [k for k, _ in trace.fused]
    assert summary["timings_ms"]["depth_latency_ms"] >= DEPTH_S * 1e3
    assert_worker_gone(summary, loop_run)
    assert len(fw.packets("stop")) == 1, "landed and stopped the motors"


def test_a_depth_fault_on_the_worker_lands_and_names_the_plugin_and_frame(tmp_path):
    trace = Trace()
    trace.fail_at = 2
    summary, loop_run, fw, _ = fly(tmp_path, trace, "fault")
    assert summary["outcome"] == "error"
    assert summary["failure"]["kind"] == "depth" and summary["failure"]["name"] == "slow-index"
    assert summary["failure"]["frame"] >= 2 and "depth network crashed" in summary["reason"]
    assert summary["landing"]["hovered"] and summary["landing"]["landed"]
    assert len(fw.packets("stop")) == 1
    assert (tmp_path / "fault" / "summary.json").exists()
    assert_own_poses(trace)
    assert_worker_gone(summary, loop_run)


def test_a_frozen_worker_stops_the_run_through_the_blind_flight_watch(tmp_path):
    trace = Trace()
    trace.freeze_after, trace.freeze_s = 0, 2.5  # frame 0 is fused, then depth stops arriving
    summary, loop_run, fw, _ = fly(tmp_path, trace, "frozen", frame_timeout_s=1.0, max_time_s=10.0)
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "blind_flight", summary["reason"]
    assert summary["frames"] == 1 and [k for k, _ in trace.fused] == [0]
    assert summary["landing"]["landed"] and len(fw.packets("stop")) == 1
    assert_worker_gone(summary, loop_run)  # the stuck estimate finished after the landing; the thread ended
