"""A Crazyflie config whose camera is missing is the config's mistake: one line, exit 2, no run
folder (issue 26 item 10), never an `error` run after the vehicle started."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from mononav_core.cli import main
from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_vehicles.crazyflie import camera_source
from mononav_vehicles.crazyflie.camera_source import video_device_problem
from mononav_vehicles.crazyflie.params import CrazyflieParams

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "crazyflie.yaml"


def crazyflie_config(tmp_path: Path, camera_source_line: str) -> Path:
    """configs/crazyflie.yaml with another camera_source, in tmp_path/cfg (its ../runs: tmp_path/runs)."""
    text = CONFIG.read_text()
    assert "  camera_source: 0\n" in text
    folder = tmp_path / "cfg"
    folder.mkdir()
    path = folder / "crazyflie.yaml"
    path.write_text(text.replace("  camera_source: 0\n", f"  camera_source: {camera_source_line}\n"))
    return path


def test_a_missing_video_file_is_one_line_exit_2_and_no_run_folder(tmp_path, capsys):
    config = crazyflie_config(tmp_path, "flight.avi")
    for command in (["config", "check"], ["run"]):
        assert main([*command, str(config)]) == 2
        out, err = capsys.readouterr()
        lines = err.strip().splitlines()
        assert lines == [f"mononav: error: {config}: vehicle.camera_source: no such video file "
                         f"{config.parent / 'flight.avi'} (expected a device index, a video file relative to the "
                         f"config, or a stream URL), got 'flight.avi'"], err
        assert "outcome=" not in out
    assert not (tmp_path / "runs").exists()


def test_an_existing_video_file_device_index_or_stream_validates(tmp_path):
    config = crazyflie_config(tmp_path, "flight.avi")
    (config.parent / "flight.avi").write_bytes(b"")
    assert load_config(config, PluginRegistry()).components["vehicle"].params.camera_source == "flight.avi"
    for source in (0, "2", "rtsp://camera/stream"):  # devices are checked when the vehicle is built
        CrazyflieParams.model_validate({"camera_source": source}, context={"config_dir": tmp_path})
    CrazyflieParams(camera_source="not-yet.avi")  # built in code (no config folder): checked at start()


def test_the_shipped_config_still_validates_without_its_camera():
    # `config check` on a machine that is not the one that flies: the device index is not looked up.
    assert load_config(CONFIG, PluginRegistry()).components["vehicle"].params.camera_source == 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="index N is /dev/videoN only on Linux (V4L2)")
def test_a_missing_or_unreadable_video_device_is_named_without_opening_it(tmp_path, monkeypatch):
    dev = tmp_path / "dev"
    dev.mkdir()
    assert video_device_problem(0, dev) == (
        f"camera_source 0: no video device {dev}/video0 on this machine (video devices: none); connect the video "
        "receiver, or set vehicle.camera_source to its index, a video file or a stream URL")
    assert "(video devices: none)" in video_device_problem(-1, dev)
    for name in ("video2", "video10", "video-meta"):
        (dev / name).touch()
    assert f"no video device {dev}/video0 on this machine (video devices: {dev}/video2, {dev}/video10)" in \
        video_device_problem(0, dev)
    assert video_device_problem(2, dev) is None and video_device_problem(-1, dev) is None
    monkeypatch.setattr(camera_source.os, "access", lambda path, mode: False)
    assert video_device_problem(10, dev) == (f"camera_source 10: no permission to open {dev}/video10 "
                                             "(add your user to the 'video' group and log in again)")


def test_off_linux_a_device_index_is_left_to_the_camera_start(tmp_path, monkeypatch):
    monkeypatch.setattr(camera_source.sys, "platform", "darwin")
    assert video_device_problem(0, tmp_path) is None


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="index N is /dev/videoN only on Linux (V4L2)")
def test_a_run_without_its_video_device_is_one_line_exit_2_and_no_run_folder(tmp_path, capsys):
    index = next(i for i in range(99, 200) if not Path(f"/dev/video{i}").exists())
    config = crazyflie_config(tmp_path, str(index))
    assert main(["config", "check", str(config)]) == 0  # the checking machine need not have the camera
    capsys.readouterr()
    assert main(["run", str(config)]) == 2  # refused while the vehicle is built: nothing started
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        f"mononav: error: {config}: vehicle (crazyflie): camera_source {index}: no video device /dev/video{index} "
        "on this machine (video devices: "), err
    assert "outcome=" not in out
    runs = tmp_path / "runs"
    assert not runs.exists() or not any(runs.iterdir()), list(runs.iterdir())  # no run folder kept
