"""Shared pieces of the MAVLink tests (no tests here): a started stand-in and fast vehicle params.

Test files import it by name (this folder is on pytest's ``pythonpath``)."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from mononav_vehicles.live_vehicle import poll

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
    """Vehicle params with a small rendered camera and short timeouts: a flight takes seconds.
    The link timeouts leave room for a loaded test machine: a 0.71 s pause of the telemetry
    threads under pytest-xdist once latched "link lost" during takeoff at state_timeout_s 0.5."""
    params = dict(
        sim_camera={"world": {"family": "straight-hallway"},
                    "camera": {"intrinsics": SMALL_CAMERA, "frame_rate_hz": 10.0, "latency_s": 0.05,
                               "render_scale": 1.0}},
        height_m=0.5,
        takeoff_hold_s=0.1,
        connect_timeout_s=5.0,
        estimator_timeout_s=5.0,
        heartbeat_timeout_s=2.5,
        state_timeout_s=1.0,
        land_timeout_s=10.0,
        camera_timeout_s=1.0,
        hold_last_setpoint_s=0.2,
    )
    if connection is not None:
        params["connection"] = connection
    params.update(overrides)
    return params


def build_vehicle(connection=None, output_dir=None, config_dir=None, **overrides):
    from mononav_core.interfaces import Context
    from mononav_vehicles.mavlink import MavlinkVehicle

    params = MavlinkVehicle.Params.model_validate(fast_params(connection, **overrides))
    context = Context(output_dir=output_dir) if config_dir is None else Context(config_dir=Path(config_dir),
                                                                               output_dir=output_dir)
    return MavlinkVehicle(params, context)


VIDEO_WIDTH, VIDEO_HEIGHT = 64, 48


def write_video(path: Path, frames: int = 200, fps: float = 30.0) -> Path:
    """A small MJPG video written with cv2.VideoWriter: frame i has brightness i (mod 256) and a
    pure red left half (BGR (0, 0, 255)), which checks the conversion to RGB."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (VIDEO_WIDTH, VIDEO_HEIGHT))
    assert writer.isOpened(), "cv2.VideoWriter cannot write MJPG here"
    for i in range(frames):
        image = np.full((VIDEO_HEIGHT, VIDEO_WIDTH, 3), i % 256, np.uint8)
        image[:, : VIDEO_WIDTH // 2] = (0, 0, 255)
        writer.write(image)
    writer.release()
    return path


def write_intrinsics(path: Path, width: int = VIDEO_WIDTH, height: int = VIDEO_HEIGHT):
    """A MonoNav intrinsics.json (pinhole, fx = fy = 50) of a width x height camera; the camera."""
    from mononav_core.camera import PinholeCamera, save_intrinsics_json

    camera = PinholeCamera(width, height, 50.0, 50.0, (width - 1) / 2, (height - 1) / 2)
    save_intrinsics_json(camera, path)
    return camera


def video_params(**overrides) -> dict:
    """fast_params with an OpenCV capture instead of the sim camera (camera_source and
    intrinsics_path relative to the config folder, as a user writes them)."""
    params = fast_params(**{"camera_source": "camera.avi", "intrinsics_path": "intrinsics.json", **overrides})
    del params["sim_camera"]
    return params


def wait_until(predicate, timeout_s: float = 5.0) -> bool:
    return poll(predicate, timeout_s, period_s=0.01)
