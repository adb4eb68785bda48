"""run.pipelined_depth in the navigation loop, with the toy components.

A real-time variant of the toy corridor vehicle (``is_simulated`` False; each setpoint takes a
tenth of its duration in wall time) and a slow copy of the toy truth depth make the worker lag
behind the loop. Checked by counts and identities, never by timing: which mode ``auto`` picks,
that each fusion used its own frame's depth and pose, the bounded warm start, and that the
worker thread ends by every ending (goal, fault, Ctrl-C, vehicle failure, blind flight).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import yaml

from core_helpers import run_in_child_pytest, write_toy_config
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.runner import execute_run

WALL_PER_SIM = 0.1  # the real-time toy spends this much wall time per simulated second
DEPTH_S = 0.03  # the slow toy depth's wall time per view (0.3 simulated seconds)


class Trace:
    def __init__(self):
        self.delivered: dict[int, np.ndarray] = {}  # frame index -> pose the vehicle delivered
        self.truth: dict[int, np.ndarray] = {}  # frame index -> the depth estimated for it
        self.fused: list[tuple[np.ndarray, np.ndarray]] = []  # (depth, pose) as the map got them
        self.depth_threads: set[str] = set()
        self.map_points_at_plans: list[int] = []
        self.freeze_after: int | None = None
        # Set by a test: each estimate after the first returns only once the loop has flown this many
        # more setpoints, so "the loop never waits for depth" is a count, not a race.
        self.gate_steps: int | None = None
        self.applied = 0
        self.flying = True
        self.changed = threading.Condition()
        self.loop_waited: list[int] = []  # frames whose estimate the loop waited for (a gate timed out)

    def count_step(self):
        with self.changed:
            self.applied += 1
            self.changed.notify_all()

    def end_flight(self):
        with self.changed:
            self.flying = False
            self.changed.notify_all()

    def gate(self, frame_index: int, first: bool):
        """Hold an estimate until the loop has flown ``gate_steps`` more setpoints (or has ended)."""
        if self.gate_steps is None or first:
            return
        with self.changed:
            target = self.applied + self.gate_steps
            # The timeout only breaks a deadlock: a loop that waits for this estimate never flies on.
            if not self.changed.wait_for(lambda: self.applied >= target or not self.flying, timeout=120):
                self.loop_waited.append(frame_index)


@pytest.fixture
def trace(registry):
    trace = Trace()
    corridor = registry.load("vehicles", "toy-corridor")
    truth = registry.load("depth", "toy-truth")
    points = registry.load("maps", "toy-points")
    straight = registry.load("planners", "toy-straight")

    class RealTimeCorridor(corridor):
        @property
        def is_simulated(self):
            return False

        def observe(self):
            observation = super().observe()
            if observation.frame is not None:
                trace.delivered[observation.frame.index] = np.array(observation.frame.T_world_camera)
            return observation

        def apply(self, setpoint):
            time.sleep(setpoint.duration_s * WALL_PER_SIM)
            result = super().apply(setpoint)
            trace.count_step()
            return result

        def hover(self, duration_s=0.5):
            trace.end_flight()
            return super().hover(duration_s)

        def land(self):
            trace.end_flight()
            return super().land()

    class SlowTruth(truth):
        def estimate(self, view, history=()):
            trace.depth_threads.add(threading.current_thread().name)
            if trace.freeze_after is not None and view.frame_index > trace.freeze_after:
                time.sleep(1.0)  # stuck for 10 simulated seconds
            time.sleep(DEPTH_S)
            trace.gate(view.frame_index, first=not trace.truth)
            depth = super().estimate(view, history)
            trace.truth[view.frame_index] = depth.depth_m
            return depth

    class RecordingPoints(points):
        def integrate(self, depth, T_world_camera, color=None):
            trace.fused.append((np.array(depth.depth_m), np.array(T_world_camera)))
            return super().integrate(depth, T_world_camera, color)

    class CountingStraight(straight):
        def plan(self, state, goal, map):
            trace.map_points_at_plans.append(len(map.occupied_points()))
            return super().plan(state, goal, map)

        def straight_plan(self, state):
            trace.map_points_at_plans.append(-1)  # a warm-start plan (checked against the map by the loop)
            return super().straight_plan(state)

    registry.register("vehicles", "toy-realtime", RealTimeCorridor)
    registry.register("depth", "toy-slow-truth", SlowTruth)
    registry.register("maps", "toy-recording-points", RecordingPoints)
    registry.register("planners", "toy-counting-straight", CountingStraight)
    return trace


def fly(tmp_path, registry, name="run", signals=None, **sections):
    cfg = load_config(write_toy_config(tmp_path, **sections), registry)
    return execute_run(cfg, registry, tmp_path / name, signals=signals)


REALTIME = dict(vehicle={"type": "toy-realtime"}, depth={"type": "toy-slow-truth"}, map={"type": "toy-recording-points"},
                planner={"type": "toy-counting-straight"})


def realtime(run=None, vehicle=None, depth=None):
    out = {k: dict(v) for k, v in REALTIME.items()}
    out["run"] = {"warm_start_plans": 1, "max_time_s": 30, "frame_timeout_s": 30.0, **(run or {})}
    out["vehicle"].update(vehicle or {})
    out["depth"].update(depth or {})
    return out


def fused_indices(run_dir) -> list[int]:
    return [int(r.split(",")[0]) for r in (run_dir / "frames.csv").read_text().splitlines()[1:]]


def assert_worker_gone(summary, run):
    assert summary["pipelined_depth"]["worker_ended"] is True
    assert not run.depth_worker.alive
    assert not any(t.name == "mononav-depth" and t.is_alive() for t in threading.enumerate())
    report = summary["pipelined_depth"]
    # Once the worker has ended, every submitted frame was estimated, dropped or failed.
    assert report["submitted"] == report["estimated"] + report["dropped_frames"] + report["failed"]


def test_auto_is_sequential_for_simulated_vehicles_and_pipelined_for_real_time_ones(tmp_path, registry, trace):
    summary, run = fly(tmp_path, registry, "sim")
    assert run.depth_worker is None and "pipelined_depth" not in summary
    summary, run = fly(tmp_path, registry, "on", run={"pipelined_depth": "on"})
    assert run.depth_worker is not None and summary["pipelined_depth"]["fused"] == summary["frames"]
    summary, run = fly(tmp_path, registry, "realtime-off", **realtime(run={"pipelined_depth": "off"}))
    assert run.depth_worker is None and trace.depth_threads == {threading.current_thread().name}
    trace.depth_threads.clear()
    summary, run = fly(tmp_path, registry, "realtime-auto", **realtime())
    assert run.depth_worker is not None and trace.depth_threads == {"mononav-depth"}


def test_each_fusion_uses_its_own_frames_depth_and_pose(tmp_path, registry, trace):
    summary, run = fly(tmp_path, registry, **realtime())
    assert summary["outcome"] == "goal_reached", summary["reason"]
    indices = fused_indices(tmp_path / "run")
    assert len(indices) == summary["frames"] == len(trace.fused) == summary["pipelined_depth"]["fused"] >= 3
    assert indices == sorted(set(indices))
    for k, (depth, T) in zip(indices, trace.fused):
        assert np.array_equal(T, trace.delivered[k]), f"frame {k} fused at another frame's pose"
        assert np.array_equal(depth, trace.truth[k], equal_nan=True), f"frame {k} fused with another frame's depth"
    poses = [tuple(trace.delivered[k][:3, 3]) for k in indices]
    assert len(set(poses)) == len(poses), "the poses differ, so a mix-up would show"
    assert run.fused_frame_index == indices[-1]
    assert_worker_gone(summary, run)


def test_the_first_plan_waits_for_the_first_depth_then_the_loop_never_waits(tmp_path, registry, trace):
    # Every estimate after the first is held until the loop has flown 3 more setpoints: a loop that
    # waited for depth would never get there (the gate then times out and records the frame). So
    # the counts below follow from the code's guarantee, whatever the scheduler does.
    trace.gate_steps = 3
    summary, run = fly(tmp_path, registry, **realtime(run={"warm_start_plans": 0}))
    assert summary["outcome"] == "goal_reached", summary["reason"]
    assert trace.loop_waited == [], f"the loop waited for the depth of frames {trace.loop_waited}"
    assert trace.map_points_at_plans[0] > 0, "the first plan saw the first frame's depth"
    report = summary["pipelined_depth"]
    assert 0 < report["warm_start_wait_s"]  # the first estimate sleeps DEPTH_S before it returns
    # Depth lags the loop by construction: frames that came while an estimate was held were
    # superseded, and each fused estimate spans at least 3 flown setpoints.
    assert report["fused"] >= 2 and report["dropped_frames"] > 0
    assert report["fused"] < report["submitted"]
    assert summary["steps"] >= 3 * (report["fused"] - 1) > report["fused"]
    assert_worker_gone(summary, run)


def test_a_worker_fault_is_raised_in_the_loop_lands_and_saves(tmp_path, registry, trace):
    summary, run = fly(tmp_path, registry, **realtime(depth={"fail_on_frame": 3}))
    assert summary["outcome"] == "error" and "toy depth failure" in summary["reason"]
    assert summary["failure"] == {"kind": "depth", "name": "toy-slow-truth", "frame": summary["failure"]["frame"]}
    assert summary["failure"]["frame"] >= 3 and summary["pipelined_depth"]["failed"] == 1
    assert summary["landing"] == {"hovered": True, "landed": True, "error": None}
    assert (tmp_path / "run" / "summary.json").exists()
    assert_worker_gone(summary, run)


def ctrl_c_ends_the_worker(tmp_path, registry, trace):
    """test_ctrl_c_and_a_vehicle_failure_end_the_worker's Ctrl-C, run by it in a child pytest."""
    from mononav_core.signals import SignalGuard

    with SignalGuard() as signals:  # the guard `mononav run` flies under
        summary, run = fly(tmp_path, registry, "ctrl-c", signals=signals, **realtime(vehicle={"interrupt_after_steps": 12}))
    assert summary["outcome"] == "interrupted" and summary["landing"]["landed"]
    assert_worker_gone(summary, run)


def test_ctrl_c_and_a_vehicle_failure_end_the_worker(tmp_path, registry, trace):
    # A real SIGINT to its own process: in a child pytest (see test_core_loop's Ctrl-C test).
    run_in_child_pytest(__file__, "ctrl_c_ends_the_worker", tmp_path)
    summary, run = fly(tmp_path, registry, "camera", **realtime(vehicle={"fail_after_frames": 6}))
    assert summary["outcome"] == "error" and "toy camera failure" in summary["reason"]
    assert_worker_gone(summary, run)


def test_a_frozen_worker_stops_the_run_as_blind_flight(tmp_path, registry, trace):
    trace.freeze_after = 1
    summary, run = fly(tmp_path, registry, **realtime(run={"frame_timeout_s": 1.0}))
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "blind_flight", summary["reason"]
    assert "no fresh fused depth for" in summary["reason"], summary["reason"]
    assert summary["frames"] <= 2 and summary["landing"]["landed"]
    assert_worker_gone(summary, run)  # the stuck estimate ended after the landing


def test_the_setting_is_validated_and_shown(tmp_path, registry):
    with pytest.raises(ConfigError) as err:
        load_config(write_toy_config(tmp_path, run={"pipelined_depth": "sometimes"}), registry)
    message = str(err.value)
    assert "\n" not in message and "run.pipelined_depth" in message and "'auto', 'on' or 'off'" in message
    # YAML 1.1 reads a bare on/off as a boolean: it is the word again.
    path = write_toy_config(tmp_path)
    path.write_text(path.read_text().replace("run:\n", "run:\n  pipelined_depth: on\n"))
    assert yaml.safe_load(path.read_text())["run"]["pipelined_depth"] is True
    config = load_config(path, registry)
    assert config.run.pipelined_depth == "on"
    assert "pipelined_depth: 'on'" in config.to_yaml()
    assert "pipelined_depth: auto" in load_config(write_toy_config(tmp_path), registry).to_yaml()
