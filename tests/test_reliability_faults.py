"""The plugin fault wrapper (mononav_core.faults, issue 14 item 2b), in isolation: the ``faults:``
section validates like the others, a wrapped component is the original in everything but the
faulted call, and each kind does what it names at the frames it names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core_helpers import write_toy_config
from mononav_core import faults as faults_module
from mononav_core.config import load_config, resolve_config
from mononav_core.errors import ConfigError
from mononav_core.faults import FaultSpec, InjectedFault, apply_faults, unwrap
from mononav_core.interfaces import DepthEstimator, Planner, Vehicle
from mononav_core.loop import build_components
from mononav_core.types import DepthImage, Plan, View


def config_with(tmp_path, registry, faults):
    return load_config(write_toy_config(tmp_path, faults=faults), registry)


def components(tmp_path, registry, faults=()):
    config = config_with(tmp_path, registry, list(faults))
    comps = build_components(config)
    built = {s: getattr(comps, s) for s in ("vehicle", "depth", "map", "planner")}
    return config, built


def view(camera, frame_index, depth=None):
    shape = camera.shape
    gt = np.full(shape, 2.0, np.float32) if depth is None else depth
    return View(np.zeros((*shape, 3), np.uint8), camera, np.eye(4), 0.0, frame_index=frame_index, ground_truth_depth_m=gt)


# -- the config section ---------------------------------------------------------------------------
def test_faults_section_is_validated_and_dumped(tmp_path, registry):
    config = config_with(tmp_path, registry, [{"target": "depth", "kind": "nan_depth", "at_frame": 4, "frames": 2}])
    (spec,) = config.faults
    assert (spec.target, spec.kind, spec.at_frame, spec.frames, spec.call) == ("depth", "nan_depth", 4, 2, "estimate")
    again = resolve_config(config.dump(), registry, config_dir=tmp_path)
    assert again.faults == config.faults
    assert "faults" not in load_config(write_toy_config(tmp_path), registry).dump()


@pytest.mark.parametrize("entry, expected", [
    ({"target": "depth", "kind": "nan_deph"}, "faults[0].kind: Input should be"),
    ({"target": "camera", "kind": "raise"}, "faults[0].target: Input should be 'depth', 'map', 'planner' or 'vehicle'"),
    ({"target": "map", "kind": "nan_depth"}, "faults[0]: kind nan_depth returns a depth image: target must be depth, got map"),
    ({"target": "depth", "kind": "nan_setpoint"}, "kind nan_setpoint changes a plan: target must be planner"),
    ({"target": "depth", "kind": "raise", "at_frame": -1}, "faults[0].at_frame: Input should be greater than or equal to 0"),
    ({"target": "planner", "kind": "slow", "factor": ".inf"}, "faults[0].factor: Input should be a finite number"),
    ({"target": "planner", "kind": "raise", "when": 3}, "faults[0].when: unknown key"),
    ({"target": "vehicle", "kind": "raise", "method": "_secret"}, "expected the name of a public method"),
])
def test_bad_fault_entries_are_one_line(tmp_path, registry, entry, expected):
    path = write_toy_config(tmp_path, faults=[entry])
    path.write_text(path.read_text().replace("'.inf'", ".inf"))
    with pytest.raises(ConfigError) as info:
        load_config(path, registry)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg and expected in msg, msg


def test_faults_must_be_a_list(tmp_path, registry):
    with pytest.raises(ConfigError, match=r"faults: expected a list of \{target"):
        config_with(tmp_path, registry, {"target": "depth"})


# -- the wrapper delegates everything else ---------------------------------------------------------
def test_wrapped_component_is_the_original_but_for_the_faulted_call(tmp_path, registry):
    specs = [FaultSpec(target="vehicle", kind="raise", method="apply", at_frame=0)]
    _, built = components(tmp_path, registry)
    out = apply_faults(built, specs)
    vehicle, original = out["vehicle"], built["vehicle"]
    assert out["depth"] is built["depth"] and out["planner"] is built["planner"]
    assert isinstance(vehicle, Vehicle) and isinstance(vehicle, type(original)) and unwrap(vehicle) is original
    assert vehicle.provides == original.provides and vehicle.params is original.params
    assert vehicle.camera == original.camera and vehicle.is_simulated == original.is_simulated
    vehicle.some_attribute = 7  # state is shared both ways
    assert original.some_attribute == 7
    state = vehicle.start()
    assert original.clock_s() == vehicle.clock_s() and state is not None
    with pytest.raises(InjectedFault, match=r"injected fault raise \(vehicle\.apply\) at frame 0"):
        from mononav_core.types import Setpoint

        vehicle.apply(Setpoint(0.1, 0, 0, 0.5, 0.1))
    with pytest.raises(ValueError, match="has no method 'fly_away'"):
        apply_faults(built, [FaultSpec(target="vehicle", kind="raise", method="fly_away")])


def test_straight_plan_identity_survives_wrapping(tmp_path, registry):
    _, built = components(tmp_path, registry)
    planner = apply_faults(built, [FaultSpec(target="planner", kind="slow")])["planner"]
    assert isinstance(planner, Planner)
    # the loop refuses warm start for planners without a straight plan by this identity
    assert (type(planner).straight_plan is Planner.straight_plan) == (type(unwrap(planner)).straight_plan is Planner.straight_plan)


# -- the kinds ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, check", [
    ("nan_depth", lambda d: np.isnan(d).all()),
    ("inf_depth", lambda d: np.isposinf(d).all()),
    ("negative_depth", lambda d: (d < 0).all()),
    ("invalid_depth", lambda d: not (np.isfinite(d) & (d > 0)).any() and np.isnan(d).any() and np.isinf(d).any()
     and (d == 0).any() and (d < 0).any()),
])
def test_depth_kinds_act_from_at_frame_for_frames(tmp_path, registry, kind, check):
    _, built = components(tmp_path, registry)
    depth = apply_faults(built, [FaultSpec(target="depth", kind=kind, at_frame=2, frames=2)])["depth"]
    assert isinstance(depth, DepthEstimator)
    camera = built["vehicle"].camera.pinhole() if hasattr(built["vehicle"].camera, "pinhole") else built["vehicle"].camera
    results = {i: depth.estimate(view(camera, i)).depth_m for i in range(6)}
    for i, d in results.items():
        assert d.dtype == np.float32 and d.shape == camera.shape
        assert check(d) == (i in (2, 3)), (i, kind)


def test_wrong_shape_returns_a_half_size_image(tmp_path, registry):
    _, built = components(tmp_path, registry)
    depth = apply_faults(built, [FaultSpec(target="depth", kind="wrong_shape", at_frame=1)])["depth"]
    camera = built["vehicle"].camera
    assert depth.estimate(view(camera, 0)).depth_m.shape == camera.shape
    bad = depth.estimate(view(camera, 1))
    assert isinstance(bad, DepthImage) and bad.depth_m.shape == (camera.height // 2, camera.width // 2)


@pytest.mark.parametrize("exception, raised", [("RuntimeError", InjectedFault), ("OSError", OSError),
                                               ("MemoryError", MemoryError), ("SystemExit", SystemExit),
                                               ("KeyboardInterrupt", KeyboardInterrupt)])
def test_raise_kinds(tmp_path, registry, exception, raised):
    _, built = components(tmp_path, registry)
    depth = apply_faults(built, [FaultSpec(target="depth", kind="raise", at_frame=3, exception=exception)])["depth"]
    camera = built["vehicle"].camera
    depth.estimate(view(camera, 2))
    with pytest.raises(raised) as info:
        depth.estimate(view(camera, 3))
    if raised is SystemExit:
        assert info.value.code == 3
    else:
        assert "injected fault raise (depth.estimate) at frame 3" in str(info.value)


def test_hang_and_slow_sleep_as_configured(tmp_path, registry, monkeypatch):
    slept = []
    monkeypatch.setattr(faults_module.time, "sleep", slept.append)
    _, built = components(tmp_path, registry)
    n = iter(range(100))  # frame_index: each call is on the next frame
    out = apply_faults(built, [FaultSpec(target="map", kind="hang", at_frame=1, frames=1, duration_s=12.5),
                               FaultSpec(target="planner", kind="slow", factor=3.0)], frame_index=lambda: next(n))
    camera = built["vehicle"].camera
    frame = DepthImage(np.full(camera.shape, 2.0, np.float32), camera)
    out["map"].integrate(frame, np.eye(4))  # frame 0: no fault
    assert slept == []
    out["map"].integrate(frame, np.eye(4))  # frame 1: hangs
    assert slept == [12.5]
    out["map"].integrate(frame, np.eye(4))
    assert slept == [12.5]
    state = built["vehicle"].start()
    out["planner"].plan(state, np.array([5.0, 0.0, 0.5]), out["map"])
    assert len(slept) == 2 and slept[1] >= 0.0  # twice the measured call time


def test_frame_index_callable_sets_the_frame(tmp_path, registry):
    frame = {"n": 0}
    _, built = components(tmp_path, registry)
    planner = apply_faults(built, [FaultSpec(target="planner", kind="raise", at_frame=7)],
                           frame_index=lambda: frame["n"])["planner"]
    state = built["vehicle"].start()
    goal = np.array([5.0, 0.0, 0.5])
    for n in (0, 3, 6):
        frame["n"] = n
        planner.plan(state, goal, built["map"])
    frame["n"] = 7
    with pytest.raises(InjectedFault, match="at frame 7"):
        planner.plan(state, goal, built["map"])


@pytest.mark.parametrize("kind", ["nan_setpoint", "zero_duration_setpoint"])
def test_plan_kinds(tmp_path, registry, kind):
    _, built = components(tmp_path, registry)
    planner = apply_faults(built, [FaultSpec(target="planner", kind=kind, method="straight_plan")])["planner"]
    state = built["vehicle"].start()
    plan = planner.straight_plan(state)
    assert isinstance(plan, Plan) and plan.setpoints
    if kind == "nan_setpoint":
        assert math.isnan(plan.setpoints[0].vx_m_s)
    else:
        assert all(s.duration_s == 0.0 for s in plan.setpoints)
    clean = unwrap(planner).straight_plan(state)
    assert all(math.isfinite(s.vx_m_s) and s.duration_s > 0 for s in clean.setpoints)


def test_planner_faults_follow_the_vehicles_frames(tmp_path, registry):
    """Without frame_index the frame is the newest one vehicle.observe() delivered."""
    _, built = components(tmp_path, registry)
    out = apply_faults(built, [FaultSpec(target="planner", kind="raise", at_frame=3)], None)
    vehicle, planner = out["vehicle"], out["planner"]
    assert unwrap(vehicle) is built["vehicle"]  # wrapped only to follow the frames
    state = vehicle.start()
    goal = np.array([5.0, 0.0, 0.5])
    seen = []
    with pytest.raises(InjectedFault) as info:
        for _ in range(50):
            obs = vehicle.observe()
            if obs.frame is not None:
                seen.append(obs.frame.index)
            planner.plan(obs.state, goal, built["map"])
            from mononav_core.types import Setpoint

            vehicle.apply(Setpoint(0.2, 0, 0, 0.5, 0.1))
    assert seen and seen[-1] >= 3 and f"at frame {seen[-1]}" in str(info.value)
    assert all(i < 3 for i in seen[:-1])
