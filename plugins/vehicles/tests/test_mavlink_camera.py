"""The MAVLink vehicle's camera (issue 28, item 4): an OpenCV VideoCapture source (here a small
video written by cv2.VideoWriter in tmp_path) with a MonoNav calibration file, frames stamped on
arrival minus the measured ``camera_latency_s`` and posed from the telemetry at that stamp; the
mistakes refused before takeoff, and the end of the stream landing the vehicle."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")
cv2 = pytest.importorskip("cv2")

from mononav_core.cli import main  # noqa: E402
from mononav_core.interfaces import Context  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.mavlink import MavlinkVehicle  # noqa: E402
from mononav_vehicles.mavlink.camera import CaptureSource  # noqa: E402
from mononav_vehicles.mavlink.errors import MavlinkError  # noqa: E402
from mononav_vehicles.mavlink.standin import CMD_SET_MESSAGE_INTERVAL  # noqa: E402

from test_mavlink_helpers import (VIDEO_HEIGHT, VIDEO_WIDTH, running_standin, video_params, wait_until,  # noqa: E402
                                  write_intrinsics, write_video)


def _vehicle(folder: Path, connection: str, **overrides) -> MavlinkVehicle:
    params = MavlinkVehicle.Params.model_validate(video_params(connection=connection, **overrides))
    return MavlinkVehicle(params, Context(config_dir=folder))


@pytest.fixture
def folder(tmp_path):
    write_video(tmp_path / "camera.avi")
    write_intrinsics(tmp_path / "intrinsics.json")
    return tmp_path


def test_latency_moves_the_stamp_back_from_arrival(folder):
    """A frame arriving at host time 100 s with 0.25 s measured latency was exposed at 99.75 s."""
    for latency_s, expected in ((0.0, 100.0), (0.25, 99.75)):
        source = CaptureSource(str(folder / "camera.avi"), lambda: 100.0, latency_s=latency_s)
        source.start()
        try:
            assert source.wait_first(5.0).time_s == pytest.approx(expected, abs=1e-12)
        finally:
            source.close()


def test_video_with_calibration_gives_rgb_frames_posed_at_exposure(folder):
    latency_s = 0.3
    with running_standin("ardupilot") as standin:
        vehicle = _vehicle(folder, standin.connection_for_vehicle, camera_latency_s=latency_s)
        try:
            vehicle.start()
            calibrated = vehicle.camera
            assert (calibrated.width, calibrated.height) == (VIDEO_WIDTH, VIDEO_HEIGHT)
            assert calibrated.K[0, 0] == 50.0, "the calibration file's camera, not a named default"
            frames = []
            for _ in range(8):
                events = vehicle.apply(Setpoint(0.4, 0.0, 0.0, 0.5, 0.15))
                assert not events.must_land, events.message
                obs = vehicle.observe()
                observed_s = vehicle.clock_s()
                if obs.frame is not None:
                    frames.append((obs.frame, observed_s))
            vehicle.hover(0.1)
            vehicle.land()
        finally:
            vehicle.close()
    assert len(frames) >= 4, len(frames)
    history = vehicle.link.history
    for frame, observed_s in frames:
        assert frame.image.shape == (VIDEO_HEIGHT, VIDEO_WIDTH, 3) and frame.image.dtype == np.uint8
        left = frame.image[:, : VIDEO_WIDTH // 2 - 4].reshape(-1, 3).mean(axis=0)
        assert left[0] > 200 and left[2] < 60, f"BGR red read as RGB red, got mean RGB {left}"
        assert frame.camera is calibrated
        # Stamped on arrival minus the latency: never later than the observation minus the latency ...
        assert frame.timestamp_s <= observed_s - latency_s + 1e-9
        # ... and posed where the telemetry put the body at that stamp.
        expected = history.T_world_body_at(frame.timestamp_s) @ vehicle.T_body_camera
        assert np.allclose(frame.T_world_camera, expected, atol=1e-9)
    assert [f.index for f, _ in frames] == list(range(len(frames)))
    # Flying forward, each frame's camera lies behind where the vehicle was when it was observed.
    last, last_observed_s = frames[-1]
    body_then = history.T_world_body_at(last_observed_s)
    assert last.T_world_camera[0, 3] < body_then[0, 3], (last.T_world_camera[0, 3], body_then[0, 3])


def _refused_before_takeoff(folder, standin, match, **overrides):
    vehicle = _vehicle(folder, standin.connection_for_vehicle, **overrides)
    with pytest.raises(MavlinkError, match=match) as info:
        vehicle.start()
    vehicle.close()
    assert "\n" not in str(info.value), "one line"
    assert not standin.armed and standin.on_ground
    assert {c.fields["command"] for c in standin.commands()} <= {CMD_SET_MESSAGE_INTERVAL}, "nothing but stream requests"
    assert not standin.messages("SET_POSITION_TARGET_LOCAL_NED")
    return str(info.value)


def test_calibration_of_another_size_is_refused_before_takeoff(folder):
    write_intrinsics(folder / "small.json", 32, 24)
    with running_standin("px4") as standin:
        message = _refused_before_takeoff(folder, standin, "delivers 64x48 frames but the calibration is 32x24",
                                          intrinsics_path="small.json")
    assert "capture_width" in message


def test_missing_video_file_is_refused_before_takeoff(folder):
    with running_standin("ardupilot") as standin:
        _refused_before_takeoff(folder, standin, r"vehicle.camera_source: no such video file .*nope\.avi",
                                camera_source="nope.avi")


SHIPPED_CONFIG = Path(__file__).resolve().parents[3] / "configs" / "mavlink.yaml"


def _real_camera_config(folder: Path, camera_source: int) -> Path:
    """configs/mavlink.yaml for a real autopilot and camera: no stand-in, no sim camera; a
    connection nothing listens on (the vehicle is refused before it connects)."""
    text = SHIPPED_CONFIG.read_text()
    standin = "  standin: {flavour: ardupilot}"
    start = text.index(standin)
    text = text[:start] + "  connection: udpin:127.0.0.1:14999\n" + text[text.index("\n", start) + 1:]
    start, end = text.index("  sim_camera:"), text.index("  # camera_source: 0")
    text = text[:start] + f"  camera_source: {camera_source}\n  intrinsics_path: ../intrinsics.json\n" + text[end:]
    (folder / "cfg").mkdir()
    path = folder / "cfg" / "mavlink.yaml"  # its ../runs: folder/runs
    path.write_text(text)
    return path


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="index N is /dev/videoN only on Linux (V4L2)")
def test_a_missing_video_device_is_refused_when_the_vehicle_is_built(folder, capsys):
    """The Crazyflie's check (the same camera reader): a device index this machine lacks is the
    config's mistake, one line and exit 2 before anything connects, no run folder."""
    index = next(i for i in range(99, 200) if not Path(f"/dev/video{i}").exists())
    with pytest.raises(ValueError, match=rf"^camera_source {index}: no video device /dev/video{index} on this machine"):
        _vehicle(folder, "udpin:127.0.0.1:14999", camera_source=index)
    _vehicle(folder, "udpin:127.0.0.1:14999")  # a video file is the camera's start's to check (as before)
    config = _real_camera_config(folder, index)
    assert main(["config", "check", str(config)]) == 0  # the checking machine need not have the camera
    capsys.readouterr()
    assert main(["run", str(config)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith(f"mononav: error: {config}: vehicle (mavlink): camera_source {index}: no video device "
                          f"/dev/video{index} on this machine (video devices: ") and err.count("\n") == 1, err
    assert "outcome=" not in out and not list((folder / "runs").glob("*")), "refused before a run folder"


def test_end_of_the_stream_is_a_camera_timeout_that_lands(folder):
    write_video(folder / "short.avi", frames=45, fps=30.0)  # 1.5 s of video
    with running_standin("px4") as standin:
        vehicle = _vehicle(folder, standin.connection_for_vehicle, camera_source="short.avi", camera_timeout_s=0.4)
        try:
            vehicle.start()
            for _ in range(60):
                events = vehicle.apply(Setpoint(0.2, 0.0, 0.0, 0.5, 0.1))
                if events.must_land:
                    break
            assert events.must_land and events.message.startswith("camera timeout: nothing new for"), events.message
            assert vehicle._frames.ended, "the video reached its end"
            vehicle.hover(0.1)
            vehicle.land()
            assert wait_until(lambda: standin.on_ground and not standin.armed, 10.0), standin.events
        finally:
            vehicle.close()
    assert standin.mode == "AUTO.LAND"


def test_camera_sources_as_written_in_a_config(tmp_path):
    """Device index, URL and GStreamer pipeline pass through; a file is relative to the config."""
    p = MavlinkVehicle.Params.model_validate(video_params())
    cases = {
        0: 0,
        "2": 2,
        "rtsp://192.168.1.20:8554/cam": "rtsp://192.168.1.20:8554/cam",
        "udpsrc port=5600 ! application/x-rtp ! rtph264depay ! avdec_h264 ! videoconvert ! appsink":
            "udpsrc port=5600 ! application/x-rtp ! rtph264depay ! avdec_h264 ! videoconvert ! appsink",
        "flight.mp4": str(tmp_path / "flight.mp4"),
        "/data/flight.mp4": "/data/flight.mp4",
    }
    for written, resolved in cases.items():
        assert p.model_copy(update={"camera_source": written}).resolved_camera_source(tmp_path) == resolved, written
    pipeline = CaptureSource(cases["udpsrc port=5600 ! application/x-rtp ! rtph264depay ! avdec_h264 ! videoconvert "
                                   "! appsink"], lambda: 0.0)
    assert not pipeline._is_file, "a pipeline is a live stream: newest frame, no file pacing"
    assert CaptureSource(str(tmp_path / "flight.mp4"), lambda: 0.0)._is_file
    with pytest.raises(ValueError, match="the camera needs a calibration: set intrinsics_path"):
        params = video_params()
        del params["intrinsics_path"]
        MavlinkVehicle.Params.model_validate(params)
    assert math.isclose(p.camera_latency_s, 0.0)


def test_camera_check_reports_the_source_and_saves_frames_stamped_on_arrival(folder, capsys):
    """The latency helper of docs/mavlink.md reads the source as the vehicle does and names each
    saved frame by its arrival on the host's monotonic clock (the clock it shows in a terminal)."""
    import time

    from mononav_vehicles.mavlink import camera_check

    out = folder / "check"
    started_ms = time.monotonic() * 1000
    assert camera_check.main([str(folder / "camera.avi"), "--seconds", "1.0", "--out", str(out), "--every-s", "0.2",
                              "--no-clock"]) == 0
    ended_ms = time.monotonic() * 1000
    text = capsys.readouterr().out
    assert f"{VIDEO_WIDTH}x{VIDEO_HEIGHT}" in text and "saved" in text, text
    saved = sorted(out.glob("arrival-*.png"), key=lambda p: int(p.stem.split("-")[1]))
    assert saved, text
    stamps = [int(p.stem.split("-")[1]) for p in saved]
    assert len(set(stamps)) == len(stamps) and all(started_ms - 1 <= s <= ended_ms for s in stamps), stamps
    image = cv2.imread(str(saved[0]))
    assert image.shape == (VIDEO_HEIGHT, VIDEO_WIDTH, 3)
    assert image[:, : VIDEO_WIDTH // 2 - 4, 2].mean() > 200, "saved as the camera saw it (red stays red)"


def test_camera_check_refuses_a_missing_source_in_one_line(folder, capsys):
    from mononav_vehicles.mavlink import camera_check

    with pytest.raises(SystemExit) as info:
        camera_check.main([str(folder / "nope.avi"), "--seconds", "0.2"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no such video file" in err and "nope.avi" in err, err
