"""Shared pieces of the MAVLink tests (no tests here): a started stand-in and fast vehicle params.

Test files import it by name (this folder is on pytest's ``pythonpath``)."""

from __future__ import annotations

import contextlib
import time

SMALL_CAMERA = {"model": "pinhole", "width": 64, "height": 48, "fx": 40.0, "fy": 40.0, "cx": 31.5, "cy": 23.5}


@contextlib.contextmanager
def running_standin(flavour="ardupilot", **kwargs):
    from mononav_vehicles.mavlink.standin import AutopilotStandin

    kwargs.setdefault("start_heading_deg", 30.0)
    kwargs.setdefault("start_ned_m", (2.0, -1.0, 0.0))
    kwargs.setdefault("heartbeat_hz", 5.0)  # the autopilots' 1 Hz makes every mode confirmation a second
    standin = AutopilotStandin(flavour, **kwargs).start()
    try:
        yield standin
    finally:
        standin.close()
        assert standin.error is None, standin.error


def fast_params(connection=None, **overrides) -> dict:
    """Vehicle params with a small rendered camera and short timeouts: a flight takes seconds."""
    params = dict(
        sim_camera={"world": {"family": "straight-hallway"},
                    "camera": {"intrinsics": SMALL_CAMERA, "frame_rate_hz": 10.0, "latency_s": 0.05,
                               "render_scale": 1.0}},
        height_m=0.5,
        takeoff_hold_s=0.1,
        connect_timeout_s=5.0,
        estimator_timeout_s=5.0,
        heartbeat_timeout_s=1.5,
        state_timeout_s=0.5,
        land_timeout_s=10.0,
        camera_timeout_s=1.0,
        hold_last_setpoint_s=0.2,
    )
    if connection is not None:
        params["connection"] = connection
    params.update(overrides)
    return params


def build_vehicle(connection=None, output_dir=None, **overrides):
    from mononav_core.interfaces import Context
    from mononav_vehicles.mavlink import MavlinkVehicle

    params = MavlinkVehicle.Params.model_validate(fast_params(connection, **overrides))
    return MavlinkVehicle(params, Context(output_dir=output_dir))


def wait_until(predicate, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()
