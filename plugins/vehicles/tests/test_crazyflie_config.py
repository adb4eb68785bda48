"""configs/crazyflie.yaml is valid with the installed plugins and flies the paper's settings."""

from __future__ import annotations

from pathlib import Path

import pytest

from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.plugins import PluginRegistry

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "crazyflie.yaml"


def test_crazyflie_config_validates():
    config = load_config(CONFIG, PluginRegistry())
    vehicle = config.components["vehicle"]
    assert vehicle.name == "crazyflie"
    p = vehicle.params
    # Shipped safe: a dry run (no motor setpoints) until the user sets fly: true (docs/crazyflie.md).
    assert p.uri.startswith("radio://") and p.fly is False and p.height_m == 1.0
    assert (p.yvel_gain, p.yawrate_gain) == (0.015, 1.25)
    assert config.components["depth"].name == "zoedepth"
    assert config.components["map"].name == "tsdf"
    assert config.components["planner"].name == "primitives"
    assert config.components["planner"].params.preset == "paper-hardware"
    # The TOC cache path resolves next to the config file, not the working directory.
    assert p.toc_cache_dir == (CONFIG.parent / "cache" / "crazyflie-toc").resolve()


def test_bad_vehicle_key_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.read_text().replace("height_m: 1.0 ", "height_m: -1.0 "))
    with pytest.raises(ConfigError) as err:
        load_config(bad, PluginRegistry())
    message = str(err.value)
    assert "\n" not in message and "vehicle.height_m" in message
