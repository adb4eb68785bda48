"""The simulator's injected faults (``vehicle.faults``, issue 14): each does what it names, on
the simulated clock, the same way for a seed."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.config import validate_model
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim.vehicle import SimVehicle

EXACT_ODOMETRY = {"velocity_scale_error_std": 0.0, "velocity_noise_density_m_s": 0.0, "yaw_rate_bias_std_deg_s": 0.0,
                  "yaw_rate_noise_density_deg_s": 0.0, "height_noise_std_m": 0.0}
SMALL_CAMERA = {"model": "pinhole", "width": 32, "height": 24, "fx": 20.0, "fy": 20.0, "cx": 15.5, "cy": 11.5}


def sim(faults, seed=0, **extra):
    data = {"world": {"family": "straight-hallway"}, "camera": {"intrinsics": SMALL_CAMERA, "render_scale": 1.0},
            "faults": faults, **extra}
    params = validate_model(SimVehicle.Params, data, "vehicle", ".")
    return SimVehicle(params, Context(seed=seed, config_dir=".", output_dir=None))


def fly(vehicle, seconds, vx=0.5, step_s=0.1):
    """Fly forward, observing after every step; returns (observations, events)."""
    vehicle.start()
    t0 = vehicle.clock_s()
    observations, events = [], []
    while vehicle.clock_s() - t0 < seconds - 1e-9:
        events.append(vehicle.apply(Setpoint(vx, 0.0, 0.0, 0.4, step_s)))
        observations.append(vehicle.observe())
    return observations, events


def takeoff_s() -> float:
    """When start() hands over (the faults run on the absolute simulated clock)."""
    probe = sim([])
    probe.start()
    return probe.clock_s()


def frames_of(observations):
    return [o.frame for o in observations if o.frame is not None]


def test_fault_entries_are_typed_and_validated():
    with pytest.raises(ConfigError, match=r"vehicle\.faults\.0"):
        validate_model(SimVehicle.Params, {"faults": [{"kind": "camera_stal"}]}, "vehicle", ".")
    with pytest.raises(ConfigError, match=r"vehicle\.faults\.0\.drop_frames\.probability"):
        validate_model(SimVehicle.Params, {"faults": [{"kind": "drop_frames", "probability": 2}]}, "vehicle", ".")
    with pytest.raises(ConfigError, match=r"vehicle\.faults\.0\.camera_stall\.at_s"):
        validate_model(SimVehicle.Params, {"faults": [{"kind": "camera_stall", "at_s": float("nan")}]}, "vehicle", ".")
    with pytest.raises(ConfigError, match="faults pose_jump act on the odometry: set odometry.enabled: true"):
        validate_model(SimVehicle.Params, {"faults": [{"kind": "pose_jump"}], "odometry": {"enabled": False}}, "vehicle", ".")


def test_camera_stall_delivers_no_frame_during_the_stall():
    obs, _ = fly(sim([{"kind": "camera_stall", "at_s": 1.0, "duration_s": 1.5}]), 4.0)
    stamps = [f.timestamp_s for f in frames_of(obs)]
    # start() took off for a while: the stall is on the absolute simulated clock
    assert stamps and not any(1.0 <= t < 2.5 - 1e-6 for t in stamps)
    assert any(t >= 2.5 for t in stamps) and any(t < 1.0 for t in stamps)
    baseline = [f.timestamp_s for f in frames_of(fly(sim([]), 4.0)[0])]
    assert any(1.0 <= t < 2.5 for t in baseline)


def test_dropped_frames_are_seeded():
    a = [f.index for f in frames_of(fly(sim([{"kind": "drop_frames", "probability": 0.5}], seed=1), 4.0)[0])]
    b = [f.index for f in frames_of(fly(sim([{"kind": "drop_frames", "probability": 0.5}], seed=1), 4.0)[0])]
    c = [f.index for f in frames_of(fly(sim([{"kind": "drop_frames", "probability": 0.5}], seed=2), 4.0)[0])]
    full = [f.index for f in frames_of(fly(sim([]), 4.0)[0])]
    assert a == b and a != c and len(a) < len(full) and set(a) <= set(full)


def test_duplicated_frames_come_twice():
    indices = [f.index for f in frames_of(fly(sim([{"kind": "duplicate_frames", "probability": 1.0}]), 3.0)[0])]
    assert len(indices) > len(set(indices)) and all(indices.count(i) == 2 for i in set(indices[:-1]))


def test_frame_jitter_moves_timestamps_within_three_std():
    plain = {f.index: f.timestamp_s for f in frames_of(fly(sim([]), 3.0)[0])}
    jittered = {f.index: f.timestamp_s for f in frames_of(fly(sim([{"kind": "frame_jitter", "std_s": 0.02}]), 3.0)[0])}
    errors = np.array([jittered[i] - plain[i] for i in plain if i in jittered])
    assert np.any(np.abs(errors) > 1e-4) and np.all(np.abs(errors) <= 0.06 + 1e-9)


def test_pose_jump_moves_the_estimate_not_the_truth():
    v = sim([{"kind": "pose_jump", "at_s": 1.0, "offset_m": [0.0, 0.8, 0.0]}], odometry=EXACT_ODOMETRY)
    fly(v, 2.0)
    est, true = v._estimated_state().position_m, v.true_state().position_m
    assert est[1] - true[1] == pytest.approx(0.8, abs=1e-6) and abs(true[1]) < 0.01
    assert "pose jump" in v.ground_truth_summary()["faults"][0]


def test_odometry_freeze_holds_the_estimate():
    v = sim([{"kind": "odometry_freeze", "at_s": 0.0}], odometry=EXACT_ODOMETRY)
    v.start()
    before = v._estimated_state().position_m.copy()
    for _ in range(10):
        v.apply(Setpoint(0.5, 0.0, 0.0, 0.4, 0.1))
    assert np.allclose(v._estimated_state().position_m[:2], before[:2]) and v.true_state().position_m[0] > before[0] + 0.2


def test_link_loss_holds_then_asks_to_land():
    at_s = round(takeoff_s() + 0.5, 1)
    v = sim([{"kind": "link_loss", "at_s": at_s, "duration_s": 5.0, "land_after_s": 0.3}])
    v.start()
    while v.clock_s() < at_s - 1e-9:
        assert not v.apply(Setpoint(0.0, 0.0, 0.0, 0.4, 0.1)).message
    x0 = v.true_state().position_m[0]
    first = v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.2))
    assert not first.must_land and "setpoint not received" in first.message
    assert v.observe().frame is None  # no video over a lost link
    second = v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.2))
    assert second.must_land and "link to the vehicle lost" in second.message
    assert abs(v.true_state().position_m[0] - x0) < 0.05  # the commands never arrived


def test_short_link_loss_recovers():
    at_s = round(takeoff_s() + 0.5, 1)
    obs, events = fly(sim([{"kind": "link_loss", "at_s": at_s, "duration_s": 0.3, "land_after_s": 1.0}]), 3.0)
    assert not any(e.must_land for e in events) and any("setpoint not received" in e.message for e in events)
    assert [f for f in frames_of(obs) if f.timestamp_s > at_s + 0.5]


def test_battery_low_asks_to_land():
    _, events = fly(sim([{"kind": "battery_low", "at_s": round(takeoff_s() + 1.0, 1)}]), 3.0)
    landing = [e for e in events if e.must_land]
    assert landing and "battery low" in landing[0].message
