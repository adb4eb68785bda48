"""Bad inputs (issue 14): every one is a single line naming the file / key, never a traceback
or a silent wrong run. One test per defect (D-numbers of issue 14)."""

from __future__ import annotations

import math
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
    ({"camera": {"intrinsics": {"model": "pinhole", "width": 100000, "height": 100000, "fx": 5e4, "fy": 5e4,
                                "cx": 5e4, "cy": 5e4}}}, "vehicle.camera.intrinsics", "too large to simulate"),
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
