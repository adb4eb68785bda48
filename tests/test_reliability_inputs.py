"""Bad inputs (issue 14): every one is a single line naming the file / key, never a traceback
or a silent wrong run. One test per defect (D-numbers of issue 14)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from core_helpers import write_toy_config
from mononav_core.config import load_config, load_yaml
from mononav_core.errors import ConfigError, InputError


def config_error(path, registry, overrides=()):
    with pytest.raises(ConfigError) as info:
        load_config(path, registry, list(overrides))
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path)), message
    return message


# -- D1: undecodable or absurdly nested YAML --------------------------------------------------
def test_non_utf8_config_is_one_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_bytes(b"seed: 1\nrun: {max_time_s: 5}\n# caf\xe9\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: not UTF-8 text \(byte 0xe9"):
        load_yaml(path)


def test_deeply_nested_yaml_is_one_line(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("a: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ConfigError, match=r"deep\.yaml: invalid YAML \(nested too deeply\)"):
        load_yaml(path)


# -- D8: duplicate keys ------------------------------------------------------------------------
def test_duplicate_key_is_an_error_naming_the_line(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("seed: 1\nrun:\n  max_time_s: 5\n  max_time_s: 50\n")
    with pytest.raises(ConfigError) as info:
        load_yaml(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:4:") and "duplicate key 'max_time_s' (first given on line 3)" in msg


def test_same_key_in_different_sections_is_fine(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("a: {x: 1}\nb: {x: 2}\n")
    assert load_yaml(path) == {"a": {"x": 1}, "b": {"x": 2}}


# -- D2 / D7: NaN and inf in core sections -----------------------------------------------------
@pytest.mark.parametrize("override, key", [
    ("retarget.views_yaw_deg=[.nan]", "retarget.views_yaw_deg.0"),
    ("retarget.views_pitch_deg=.inf", "retarget.views_pitch_deg"),
    ("run.goal_tolerance_m=.inf", "run.goal_tolerance_m"),
    ("run.max_time_s=.nan", "run.max_time_s"),
    ("run.replan_period_s=.inf", "run.replan_period_s"),
    ("run.hover_before_land_s=.nan", "run.hover_before_land_s"),
])
def test_non_finite_core_floats_are_refused(tmp_path, registry, override, key):
    msg = config_error(write_toy_config(tmp_path), registry, [override])
    assert f": {key}: " in msg and "finite" in msg


# -- D9: YAML 1.1 reads `off` as false ---------------------------------------------------------
@pytest.mark.parametrize("text, expected", [("off", "off"), ("on", "on"), ("auto", "auto"), ("false", "off")])
def test_progress_accepts_the_yaml_boolean(tmp_path, registry, text, expected):
    path = tmp_path / "p.yaml"
    path.write_text(write_toy_config(tmp_path).read_text().replace("output:\n", f"output:\n  progress: {text}\n"))
    assert load_config(path, registry).output.progress == expected


def test_crazyflie_keyboard_off_accepts_the_yaml_boolean():
    from mononav_vehicles.crazyflie.params import CrazyflieParams
    import yaml

    assert CrazyflieParams.model_validate(yaml.safe_load("keyboard: off")).keyboard == "off"
    assert CrazyflieParams.model_validate({"keyboard": "auto"}).keyboard == "auto"


# -- D4 / D6 / D7: simulator params ------------------------------------------------------------
def sim_config(tmp_path, **vehicle):
    return write_toy_config(tmp_path, vehicle={"type": "sim", **vehicle})


@pytest.mark.parametrize("vehicle, key, expected", [
    # Beyond the simulator's own bound (4096 px a side) but within any camera's (16384 px).
    ({"camera": {"intrinsics": {"model": "pinhole", "width": 6000, "height": 6000, "fx": 3e3, "fy": 3e3,
                                "cx": 3e3, "cy": 3e3}}}, "vehicle.camera.intrinsics", "too large to simulate"),
    # Beyond every camera's bound: refused by the camera model itself, naming the key and the bound.
    ({"camera": {"intrinsics": {"model": "pinhole", "width": 100000, "height": 100000, "fx": 5e4, "fy": 5e4,
                                "cx": 5e4, "cy": 5e4}}}, "vehicle.camera.intrinsics", "beyond the bound of 16384 px"),
    ({"physics_step_s": 1e-9}, "vehicle.physics_step_s", "greater than or equal to 0.0001"),
    ({"world": {"length_m": 1e7}}, "vehicle.world.length_m", "less than or equal to 1000"),
    ({"world": {"obstacles": [{"kind": "box", "center_xy_m": [".nan", 0]}]}}, "vehicle.world.obstacles.0", "finite"),
    ({"world": {"obstacles": [{"kind": "column", "center_xy_m": [3, ".inf"]}]}}, "vehicle.world.obstacles.0", "finite"),
    ({"dynamics": {"max_speed_m_s": ".inf"}}, "vehicle.dynamics.max_speed_m_s", "finite"),
])
def test_sim_params_bound_resources_and_refuse_non_finite(tmp_path, registry, vehicle, key, expected):
    import yaml

    path = sim_config(tmp_path, **vehicle)
    # write_toy_config dumps ".nan" as a string: put real YAML NaN/inf back.
    path.write_text(path.read_text().replace("'.nan'", ".nan").replace("'.inf'", ".inf"))
    assert yaml.safe_load(path.read_text())
    msg = config_error(path, registry)
    assert f": {key}" in msg and expected in msg, msg


def test_sim_world_errors_name_the_config_file(tmp_path, registry):
    from mononav_core.loop import build_components

    path = sim_config(tmp_path, world={"family": "straight-hallway",
                                       "obstacles": [{"kind": "column", "center_xy_m": [0, 0], "radius_m": 0.3}]})
    config = load_config(path, registry)
    with pytest.raises(ConfigError) as info:
        build_components(config)
    msg = str(info.value)
    assert msg.startswith(f"{path}: vehicle (sim): world.start_xy_m:") and "not free" in msg and "\n" not in msg


@pytest.mark.parametrize("map_type", ["occupancy", "tsdf"])
def test_map_voxel_size_is_bounded(tmp_path, registry, map_type):
    path = write_toy_config(tmp_path, map={"type": map_type, "voxel_size_m": 1e-4})
    msg = config_error(path, registry)
    assert ": map.voxel_size_m: " in msg and "greater than or equal to 0.01" in msg


# -- D10 / D11 / D13: MonoNav recordings ---------------------------------------------------------
def mononav_sample(tmp_path, n=4):
    from mononav_fixture import write_sample

    folder = tmp_path / "rec"
    write_sample(folder, n=n, kinect=False)
    return folder


def test_binary_pose_file_names_the_file(tmp_path):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    pose = folder / "crazyflie-poses" / "crazyflie_frame-000002.pose.txt"
    pose.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    with pytest.raises(InputError) as info:
        read_mononav(folder)
    assert str(info.value).startswith(f"{pose}: not a text pose file (binary byte 0x89")


def test_truncated_jpeg_is_refused_not_fused_as_grey(tmp_path, capfd):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    jpg = folder / "crazyflie-rgb-images" / "crazyflie_frame-000001.rgb.jpg"
    jpg.write_bytes(jpg.read_bytes()[: len(jpg.read_bytes()) // 2])
    rec = read_mononav(folder)  # images load lazily: the error comes when the frame is read
    with pytest.raises(InputError, match=r"crazyflie_frame-000001\.rgb\.jpg: truncated JPEG \(no end-of-image marker"):
        rec[1].load_image()
    assert rec[0].load_image().shape == (48, 64, 3)
    with pytest.warns(UserWarning, match="truncated JPEG"):
        lenient = read_mononav(folder, lenient=True)
    assert [f.index for f in lenient] == [0, 2, 3]
    assert "Corrupt JPEG" not in capfd.readouterr().err  # no libjpeg warnings leak


def test_unreadable_image_says_why_not_invalid_jpeg(tmp_path, monkeypatch):
    from mononav_core.datasets.recording import read_rgb

    image = tmp_path / "x.jpg"
    image.write_bytes(b"\xff\xd8\xff\xd9")

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(InputError, match=r"x\.jpg: cannot read image \(Permission denied\)"):
        read_rgb(image)


@pytest.mark.parametrize("lines, expected", [
    ("000000 0.0\n000001 nan\n000002 0.5\n000003 0.75\n", r"crazyflie-timestamps\.txt:2: time of frame 1 is nan"),
    ("000000 0.0\n000001 0.25\n000001 0.3\n000002 0.5\n000003 0.75\n", r":3: frame 1 given twice \(first on line 2\)"),
    ("000000 0.0\n000001 -1.1\n000002 0.5\n000003 0.75\n", r"frame 1 at -1\.100000 s is not after frame 0 at 0\.000000 s"),
    ("000000 0.0\n000001 0.25\n000002 0.25\n000003 0.75\n", r"frame 2 at 0\.250000 s is not after frame 1"),
])
def test_bad_timestamps_are_refused(tmp_path, lines, expected):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    (folder / "crazyflie-timestamps.txt").write_text(lines)
    with pytest.raises(InputError, match=expected):
        read_mononav(folder)
    with pytest.warns(UserWarning):
        lenient = read_mononav(folder, lenient=True)
    times = [f.timestamp_s for f in lenient]
    assert all(math.isfinite(t) for t in times) and all(b > a for a, b in zip(times, times[1:]))


# -- D14: TUM lists must stay inside the dataset -------------------------------------------------
@pytest.mark.parametrize("escape", ["../outside.png", "/etc/hostname", "rgb/../../outside.png"])
def test_tum_paths_outside_the_dataset_are_refused(tmp_path, escape):
    import cv2
    from tum_fixture import write_tum

    from mononav_core.datasets.tum import read_tum

    folder = tmp_path / "tum"
    write_tum(folder, n=3)
    cv2.imwrite(str(tmp_path / "outside.png"), np.zeros((8, 8, 3), np.uint8))
    lines = (folder / "rgb.txt").read_text().splitlines()
    stamp, _ = lines[-1].split()
    lines[-1] = f"{stamp} {escape}"
    (folder / "rgb.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=f"image '{escape}' lies outside the dataset folder"):
        read_tum(folder)
    with pytest.warns(UserWarning):
        assert len(read_tum(folder, lenient=True)) == 2


# -- D23b: cflib connect failures are one line ---------------------------------------------------
@pytest.mark.parametrize("uri, expected", [
    # cflib's reason for a missing USB radio depends on its driver state (once another test has
    # initialised its USB drivers it reports no driver for the URI): either is cflib's one line.
    ("usb://0", r"(Couldn't load link driver: Could not open|No driver found or malformed URI:) usb://0"),
    ("bogus://x", r"No driver found or malformed URI: bogus://x"),
])
def test_crazyflie_connect_failure_is_one_line_without_traceback(uri, expected, capfd):
    import time

    from mononav_vehicles.crazyflie.errors import CrazyflieError
    from mononav_vehicles.crazyflie.link import CrazyflieLink

    link = CrazyflieLink(uri, time.monotonic)
    with pytest.raises(CrazyflieError) as info:
        link.connect(2.0)
    assert re.fullmatch(f"cannot connect to the Crazyflie at {re.escape(uri)}: {expected}", str(info.value)), str(info.value)
    err = capfd.readouterr().err
    assert "Traceback" not in err and not re.search(expected, err), err
