"""Two-phase config validation: one clear line per mistake, overrides, resolved output."""

from pathlib import Path

import pytest
import yaml

from core_helpers import run_cli, write_toy_config
from mononav_core.config import ConfigPath, apply_overrides, load_config, resolve_config
from mononav_core.errors import ConfigError


def error_of(tmp_path, registry, overrides=(), **sections):
    path = write_toy_config(tmp_path, **sections)
    with pytest.raises(ConfigError) as info:
        load_config(path, registry, list(overrides))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    return message


def test_valid_toy_config_resolves_with_defaults(tmp_path, registry):
    cfg = load_config(write_toy_config(tmp_path), registry)
    assert cfg.components["planner"].params.min_clearance_m == 0.3
    assert cfg.run.goal_tolerance_m == 1.0
    dumped = cfg.dump()
    assert dumped["planner"] == {"type": "toy-straight", "speed_m_s": 0.5, "duration_s": 1.0, "min_clearance_m": 0.3, "lookahead_m": 1.0}
    # The shown config is itself a valid config that resolves to the same thing.
    again = resolve_config(yaml.safe_load(cfg.to_yaml()), registry, config_dir=tmp_path)
    assert again.dump() == dumped


def test_unknown_key_suggests_the_closest(tmp_path, registry):
    msg = error_of(tmp_path, registry, planner={"min_clearence_m": 0.3})
    assert "planner.min_clearence_m: unknown key; did you mean 'min_clearance_m'?" in msg


def test_unknown_plugin_lists_installed_and_suggests(tmp_path, registry):
    msg = error_of(tmp_path, registry, planner={"type": "toy-stright"})
    assert "planner.type" in msg and "did you mean 'toy-straight'" in msg and "installed:" in msg


def test_wrong_type_and_out_of_range(tmp_path, registry):
    msg = error_of(tmp_path, registry, planner={"speed_m_s": "fast"})
    assert "planner.speed_m_s" in msg and "'fast'" in msg
    msg = error_of(tmp_path, registry, planner={"speed_m_s": -1})
    assert "planner.speed_m_s" in msg and "greater than 0" in msg
    msg = error_of(tmp_path, registry, run={"goal_m": [1, 2]})
    assert "run.goal_m" in msg


def test_unknown_section_and_bad_seed(tmp_path, registry):
    assert "planer: unknown section; did you mean 'planner'?" in error_of(tmp_path, registry, planer={"x": 1})
    assert "seed: expected a non-negative integer" in error_of(tmp_path, registry, seed="abc")


def test_overrides_are_dotted_and_typed(tmp_path, registry):
    cfg = load_config(write_toy_config(tmp_path), registry, ["planner.min_clearance_m=0.25", "run.goal_m=[5, 0, 0.5]"])
    assert cfg.components["planner"].params.min_clearance_m == 0.25
    assert cfg.run.goal_m == [5.0, 0.0, 0.5]
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        apply_overrides({}, ["planner.min_clearance_m"])
    assert "planner.bogus" in error_of(tmp_path, registry, overrides=["planner.bogus=1"])


def test_yaml_syntax_error_names_the_line(tmp_path, registry):
    path = tmp_path / "bad.yaml"
    path.write_text("seed: 1\nplanner: {type: toy-straight\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:\d+: invalid YAML"):
        load_config(path, registry)


def test_relative_paths_resolve_against_the_config_folder(tmp_path, registry):
    sub = tmp_path / "cfgs"
    sub.mkdir()
    cfg = load_config(write_toy_config(sub, output={"dir": "../out"}), registry)
    assert Path(cfg.output.dir) == (tmp_path / "out").resolve()


def test_missing_file_is_one_line(tmp_path, registry):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "nope.yaml", registry)


def test_cli_config_check_and_show(tmp_path):
    good = write_toy_config(tmp_path)
    res = run_cli("config", "check", good)
    assert res.returncode == 0, res.stderr
    res = run_cli("config", "show", good, "--set", "planner.lookahead_m=2")
    assert res.returncode == 0, res.stderr
    assert yaml.safe_load(res.stdout)["planner"]["lookahead_m"] == 2.0
    res = run_cli("config", "check", good, "--set", "planner.min_clearence_m=0.3")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "did you mean 'min_clearance_m'" in lines[0] and "Traceback" not in res.stderr
