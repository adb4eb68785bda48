"""The reliability suite, in-process part (issue 14 item 3): every injected fault x {sim, dataset
vehicle} ends the way the docs promise (outcome, stop code, a reason naming the plugin and the
frame), hovering then landed, with every recorded file complete and loadable.

Subprocess runs (exit codes, signals, concurrency) are in test_reliability_signals.py."""

from __future__ import annotations

import re

import pytest

from reliability_helpers import CONFIGS, check_safe_ending, csv_rows, fly

VEHICLES = ("sim", "dataset")
FIRST_FRAME = {"sim": 4, "dataset": 0}  # the simulator's first frames go by during the takeoff

# (name, fault entry, outcome, stop code, reason pattern with the frame as group 1 or None)
ERROR_FAULTS = [
    ("depth-raise", {"target": "depth", "kind": "raise", "at_frame": 3}, "error", None,
     r"depth plugin 'toy-truth' failed on frame (\d+): InjectedFault: injected fault raise \(depth\.estimate\) at frame \1"),
    ("map-raise", {"target": "map", "kind": "raise", "at_frame": 3}, "error", None,
     r"map plugin 'toy-points' failed on frame (\d+): InjectedFault: injected fault raise \(map\.integrate\) at frame \1"),
    ("planner-raise", {"target": "planner", "kind": "raise", "at_frame": 3}, "error", None,
     r"planner plugin 'toy-straight' failed on frame (\d+): InjectedFault: injected fault raise \(planner\.plan\) at frame \1"),
    ("vehicle-raise", {"target": "vehicle", "kind": "raise", "method": "apply", "at_frame": 3}, "error", None,
     r"vehicle plugin '(?:sim|dataset)' failed on frame (\d+): InjectedFault: injected fault raise \(vehicle\.apply\) at frame \1"),
    ("depth-oserror", {"target": "depth", "kind": "raise", "exception": "OSError", "at_frame": 3}, "error", None,
     r"depth plugin 'toy-truth' failed on frame (\d+): OSError: injected fault raise \(depth\.estimate\) at frame \1"),
    ("depth-sys-exit", {"target": "depth", "kind": "raise", "exception": "SystemExit", "at_frame": 3}, "error", None,
     r"depth plugin 'toy-truth' on frame (\d+) called sys\.exit\(3\)"),
    ("depth-wrong-shape", {"target": "depth", "kind": "wrong_shape", "at_frame": 3}, "error", None,
     r"depth plugin 'toy-truth' returned DepthImage \((\d+), (\d+)\) on frame (?P<frame>\d+); "
     r"expected a DepthImage of shape \((?:\d+), (?:\d+)\)"),
    ("planner-nan-setpoint", {"target": "planner", "kind": "nan_setpoint", "at_frame": 3}, "error", "invalid_setpoint",
     r"planner plugin 'toy-straight' gave an unflyable setpoint: vx_m_s is not finite \(nan\)"),
    ("planner-zero-duration", {"target": "planner", "kind": "zero_duration_setpoint", "at_frame": 3}, "error",
     "invalid_setpoint", r"planner plugin 'toy-straight' gave an unflyable setpoint: duration_s must be > 0, got 0\.0"),
]
BLIND_FAULTS = ["nan_depth", "inf_depth", "negative_depth", "invalid_depth"]


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("name, fault, outcome, code, pattern", ERROR_FAULTS, ids=[f[0] for f in ERROR_FAULTS])
def test_plugin_fault_ends_safely_naming_plugin_and_frame(tmp_path, registry, vehicle, name, fault, outcome, code, pattern):
    fault = {**fault, "at_frame": FIRST_FRAME[vehicle] + 3}
    summary, out = fly(tmp_path, registry, CONFIGS[vehicle](faults=[fault]))
    assert summary["outcome"] == outcome, summary["reason"]
    assert summary.get("stop_code") == code
    match = re.fullmatch(pattern, summary["reason"])
    assert match, summary["reason"]
    if match.groups():
        frame = int(match.groupdict().get("frame") or match.group(1))
        assert frame >= fault["at_frame"]
        if fault["target"] in ("depth", "map"):  # every frame before it was processed and recorded
            assert all(int(r["frame"]) < frame for r in csv_rows(out / "frames.csv"))
            assert summary["failure"] == {"kind": fault["target"], "name": f"toy-{'truth' if fault['target'] == 'depth' else 'points'}",
                                          "frame": frame}
    check_safe_ending(out, summary)


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("kind", BLIND_FAULTS)
def test_invalid_depth_stops_as_blind_flight(tmp_path, registry, vehicle, kind):
    data = CONFIGS[vehicle](faults=[{"target": "depth", "kind": kind, "at_frame": FIRST_FRAME[vehicle] + 1}],
                            run={"blind_frames_max": 3})
    summary, out = fly(tmp_path, registry, data)
    assert (summary["outcome"], summary["stop_code"]) == ("stopped", "blind_flight")
    assert summary["reason"] == "blind flight: 3 frames in a row with less than 2% valid depth in every view"
    quality = summary["depth_quality"]
    assert quality["blind_frames"] == 3
    if kind in ("inf_depth", "invalid_depth"):
        assert quality["inf_pixels"] > 0 and quality["frames_with_inf_or_negative"] == 3
    if kind in ("negative_depth", "invalid_depth"):
        assert quality["negative_pixels"] > 0
    check_safe_ending(out, summary)


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_a_slow_plugin_does_not_change_a_simulated_run(tmp_path, registry, vehicle):
    clean, _ = fly(tmp_path / "clean", registry, CONFIGS[vehicle]())
    slow, out = fly(tmp_path / "slow", registry, CONFIGS[vehicle](faults=[{"target": "map", "kind": "slow", "factor": 3}]))
    for key in ("outcome", "reason", "frames", "steps", "replans", "final_estimated_world_m"):
        assert slow[key] == clean[key], key
    check_safe_ending(out, slow)


# -- simulator vehicle faults ---------------------------------------------------------------------
def sim_faulted(tmp_path, registry, fault, **run):
    from reliability_helpers import sim_config

    return fly(tmp_path, registry, sim_config(vehicle_faults=[fault], run=run or None))


@pytest.mark.parametrize("fault, code, pattern", [
    ({"kind": "camera_stall", "at_s": 1.0, "duration_s": 10.0}, "blind_flight",
     r"blind flight: no camera frame for 2\.\d+ s \(limit 2\.0 s\)"),
    ({"kind": "link_loss", "at_s": 1.0, "duration_s": 3.0, "land_after_s": 0.5}, None,
     r"link to the vehicle lost since t=1\.00 s \(over 0\.5 s\): landing"),
    ({"kind": "battery_low", "at_s": 1.5}, None, r"battery low at t=1\.\d+ s: landing"),
], ids=["camera_stall", "link_loss", "battery_low"])
def test_sim_fault_that_ends_the_run(tmp_path, registry, fault, code, pattern):
    summary, out = sim_faulted(tmp_path, registry, fault, max_time_s=8)
    assert summary["outcome"] == "stopped" and re.fullmatch(pattern, summary["reason"]), summary["reason"]
    if code is not None:
        assert summary["stop_code"] == code
    check_safe_ending(out, summary)


@pytest.mark.parametrize("fault, outcomes", [
    ({"kind": "drop_frames", "probability": 0.4}, {"timeout"}),
    ({"kind": "duplicate_frames", "probability": 0.5}, {"timeout"}),
    ({"kind": "frame_jitter", "std_s": 0.02}, {"timeout"}),
    ({"kind": "pose_jump", "at_s": 1.5, "offset_m": [0.0, 0.3, 0.0]}, {"timeout"}),
    # A frozen estimate smears the map: the planner may see an obstacle ahead and stop.
    ({"kind": "odometry_freeze", "at_s": 1.5, "duration_s": 1.0}, {"timeout", "stopped"}),
    ({"kind": "link_loss", "at_s": 1.5, "duration_s": 0.3, "land_after_s": 1.0}, {"timeout"}),
], ids=lambda f: f["kind"] if isinstance(f, dict) else "")
def test_sim_fault_the_run_flies_through(tmp_path, registry, fault, outcomes):
    summary, out = sim_faulted(tmp_path, registry, fault)
    assert summary["outcome"] in outcomes, summary["reason"]  # the toy planner flies on to the time limit
    if summary["outcome"] == "stopped":
        assert summary["reason"].startswith("planner stop:")
    saved = check_safe_ending(out, summary)
    assert saved["frames"] > 0
