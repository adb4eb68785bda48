"""Suite files: validation (one-line errors naming file and key), episode expansion, variants, paths."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from mononav_core.bench.suite import load_suite
from mononav_core.config import resolve_config
from mononav_core.errors import ConfigError
from mononav_core.plugins import PluginRegistry

REPO = Path(__file__).resolve().parents[1]


def write_suite(tmp_path: Path, body: dict, name: str = "suite.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def base_suite(**extra) -> dict:
    body = {"base": str(REPO / "configs" / "default.yaml"), "seeds": 2,
            "cases": [{"family": "straight-hallway", "world": {"random_obstacles": 2, "obstacles": []}},
                      {"name": "dead", "family": "dead-end", "expect": "stop", "seeds": [7]}],
            "variants": {"default": [], "rrt": {"planner": {"type": "rrtstar"}}, "c02": ["planner={type: primitives, preset: paper-comparison}"]}}
    body.update(extra)
    return body


def test_shipped_suites_validate_with_the_documented_sizes():
    standard = load_suite(REPO / "benchmarks" / "standard.yaml")
    families = {e.family for e in standard.episodes}
    assert len(standard.episodes) == 65
    assert families == {"straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway",
                        "open-hall-columns", "dead-end"}
    assert sum(e.expect == "stop" for e in standard.episodes) == 5
    assert all(e.family == "dead-end" for e in standard.episodes if e.expect == "stop")
    paper = load_suite(REPO / "benchmarks" / "paper-t.yaml")
    ep = paper.episodes[0]
    config = resolve_config(paper.config_data(ep), PluginRegistry(), config_dir=paper.base_path.parent)
    assert config.run.goal_m == [10.0, 5.0, 0.4]
    assert config.components["vehicle"].params.world.family == "t-intersection"
    assert len(load_suite(REPO / "benchmarks" / "smoke.yaml").episodes) == 2
    heldout = load_suite(REPO / "benchmarks" / "heldout.yaml")
    assert len(heldout.episodes) == 130  # 65 episodes x 2 variants
    assert {e.seed for e in heldout.episodes} == set(range(100, 110))  # none shared with standard's 0-9
    assert {e.family for e in heldout.episodes} == families


def test_episodes_are_cases_x_variants_x_seeds_with_ordered_overrides(tmp_path):
    suite = load_suite(write_suite(tmp_path, base_suite(set=["run.max_time_s=5"])))
    keys = [e.key for e in suite.episodes]
    assert len(keys) == len(set(keys)) == 2 * 3 + 1 * 3
    assert ("dead", "rrt", 7) in keys and ("straight-hallway", "c02", 1) in keys
    ep = next(e for e in suite.episodes if e.key == ("straight-hallway", "rrt", 1))
    data = suite.config_data(ep)
    assert data["seed"] == 1 and data["run"]["max_time_s"] == 5
    assert data["planner"] == {"type": "rrtstar"}  # a whole section replaced
    assert data["vehicle"]["world"] == {**data["vehicle"]["world"], "family": "straight-hallway", "random_obstacles": 2, "obstacles": []}
    # The base config is untouched by an episode.
    assert suite.base == yaml.safe_load((REPO / "configs" / "default.yaml").read_text())


def test_variant_selection_and_definition_from_the_command_line(tmp_path):
    suite = load_suite(write_suite(tmp_path, base_suite()))
    only = suite.with_variants(["c02"])
    assert only.variants == ("c02",) and len(only.episodes) == 3
    added = suite.with_variants(["default", "fast:planner.speed_m_s=1.0;run.max_time_s=9"])
    assert added.variants == ("default", "fast")
    data = added.config_data(next(e for e in added.episodes if e.variant == "fast"))
    assert data["planner"]["speed_m_s"] == 1.0 and data["run"]["max_time_s"] == 9
    with pytest.raises(ConfigError, match=r"--variant 'nope': not in .*suite.yaml \(variants: default, rrt, c02\)"):
        suite.with_variants(["nope"])
    with pytest.raises(ConfigError, match="expected NAME or NAME:KEY=VALUE"):
        suite.with_variants(["planner={type: rrtstar}"])


@pytest.mark.parametrize("change, message", [
    ({"seeds": 0}, r"suite.yaml: seeds: expected a seed count .*a count must be positive"),
    ({"seeds": True}, r"suite.yaml: seeds: expected a seed count \(10\), a list of seeds"),
    ({"cases": []}, r"suite.yaml: cases: "),
    ({"variants": {}}, r"suite.yaml: variants: .*at least one variant"),
    ({"bogus": 1}, r"suite.yaml: bogus: unknown key"),
    ({"base": "missing.yaml"}, r"suite.yaml: base: no config file at .*missing.yaml"),
    ({"cases": [{"family": "straight-hallway", "wrld": {}}]}, r"suite.yaml: cases\[0\].wrld: unknown key; did you mean 'world'"),
    ({"cases": [{"family": "straight-hallway"}, {"family": "straight-hallway"}]}, r"cases\[1\].name: 'straight-hallway' repeats"),
    ({"set": ["run.max_time_s"]}, r"suite.yaml: set: 'run.max_time_s': expected KEY=VALUE"),
])
def test_suite_mistakes_are_one_line_errors_naming_file_and_key(tmp_path, change, message):
    with pytest.raises(ConfigError, match=message) as info:
        load_suite(write_suite(tmp_path, base_suite(**change)))
    assert "\n" not in str(info.value)


def test_a_bad_override_is_caught_before_flying_naming_case_and_variant(tmp_path):
    body = base_suite(variants={"default": [], "typo": ["planner.min_clearence_m=0.3"]})
    with pytest.raises(ConfigError, match=r"suite.yaml: case 'straight-hallway', variant 'typo': planner.min_clearence_m: "
                                          r"unknown key; did you mean 'min_clearance_m'") as info:
        load_suite(write_suite(tmp_path, body))
    assert "\n" not in str(info.value)
    body = base_suite(cases=[{"family": "no-such-world"}])
    with pytest.raises(ConfigError, match=r"case 'no-such-world', variant 'default': vehicle.world.family"):
        load_suite(write_suite(tmp_path, body))


def test_relative_paths_resolve_against_the_suite_file(tmp_path):
    sub = tmp_path / "suites"
    sub.mkdir()
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "base.yaml").write_text((REPO / "configs" / "default.yaml").read_text())
    body = base_suite(base="../configs/base.yaml",
                      cases=[{"family": "straight-hallway", "world": {"mesh_path": "meshes/room.ply"}}],
                      variants={"default": []})
    suite = load_suite(write_suite(sub, body), check=False)
    assert suite.base_path == (tmp_path / "configs" / "base.yaml").resolve()
    data = suite.config_data(suite.episodes[0])
    assert data["vehicle"]["world"]["mesh_path"] == str((sub / "meshes" / "room.ply").resolve())
    # The base config's own relative paths keep meaning its folder (resolved against base_path's folder).
    assert data["output"]["dir"] == "../runs"
    assert json.loads(json.dumps(data))  # plain data, ready to cross to a worker
