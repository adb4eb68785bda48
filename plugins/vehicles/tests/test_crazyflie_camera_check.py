"""A Crazyflie config whose camera is missing is the config's mistake: one line, exit 2, no run
folder (issue 26 item 10), never an `error` run after the vehicle started."""

from __future__ import annotations

from pathlib import Path

import pytest

from mononav_core.cli import main
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.plugins import PluginRegistry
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
    for source in (0, "2", "rtsp://camera/stream"):  # a device belongs to the machine that flies
        CrazyflieParams.model_validate({"camera_source": source}, context={"config_dir": tmp_path})
    CrazyflieParams(camera_source="not-yet.avi")  # built in code (no config folder): checked at start()


def test_the_shipped_config_still_validates_without_its_camera():
    # `config check` on a machine that is not the one that flies: the device index is not looked up.
    assert load_config(CONFIG, PluginRegistry()).components["vehicle"].params.camera_source == 0
