"""Shared pieces of the Crazyflie tests: a registered fake Crazyflie, a short video, fast params.

Test files import it by name: this folder is on pytest's ``pythonpath`` (pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_vehicles.live_vehicle import poll

HERE = Path(__file__).resolve().parent


import crazyflie_fake_crtp as fake  # noqa: E402

WIDTH, HEIGHT = 64, 48


def write_video(path: Path, frames: int = 200, fps: float = 30.0) -> Path:
    """A small MJPG video whose frame i has brightness i (mod 256), written with cv2.VideoWriter."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (WIDTH, HEIGHT))
    assert writer.isOpened(), "cv2.VideoWriter cannot write MJPG here"
    for i in range(frames):
        image = np.full((HEIGHT, WIDTH, 3), i % 256, np.uint8)
        image[:, : WIDTH // 2, 2] = 255  # red on the left half in BGR -> checks the RGB conversion
        writer.write(image)
    writer.release()
    return path


def write_intrinsics(path: Path) -> Path:
    from mononav_core.camera import PinholeCamera, save_intrinsics_json

    save_intrinsics_json(PinholeCamera(WIDTH, HEIGHT, 50.0, 50.0, 31.5, 23.5), path)
    return path


def fast_params(tmp_path: Path, uri: str, **overrides) -> dict:
    """Vehicle params with short ramps and timeouts so a whole flight takes about a second."""
    video = tmp_path / "camera.avi"
    if not video.exists():
        write_video(video)
    intrinsics = tmp_path / "intrinsics.json"
    if not intrinsics.exists():
        write_intrinsics(intrinsics)
    params = dict(
        uri=uri,
        camera_source=str(video),
        intrinsics_path=str(intrinsics),
        keyboard="off",
        autonomy_at_start=True,
        connect_timeout_s=5.0,
        state_period_ms=10,
        health_period_ms=10,
        estimator_settle_timeout_s=3.0,
        height_m=0.5,
        takeoff_duration_s=0.3,
        takeoff_hold_s=0.1,
        land_duration_s=0.2,
        camera_timeout_s=1.0,
        state_timeout_s=0.5,
    )
    params.update(overrides)
    return params


def build_vehicle(tmp_path: Path, uri: str, **overrides):
    from mononav_core.interfaces import Context
    from mononav_vehicles.crazyflie import CrazyflieVehicle

    params = CrazyflieVehicle.Params.model_validate(fast_params(tmp_path, uri, **overrides))
    return CrazyflieVehicle(params, Context(config_dir=tmp_path))


def hover_packets(firmware, since_s: float = 0.0):
    return [r for r in firmware.packets("hover") if r.time_s >= since_s]


def wait_until(predicate, timeout_s: float = 2.0) -> bool:
    return poll(predicate, timeout_s)
