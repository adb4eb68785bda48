"""Every installed plugin combination flies a short episode and keeps the run invariants.

Combinations are built from the plugins installed in this environment (entry points), so a
third-party plugin installed next to ours is covered too. A plugin says why it cannot take part
(``combination_test_params`` returning a reason: a robot, downloaded weights, a recording) and
combinations whose requirements the vehicle does not provide are skipped with that reason.
"""

from __future__ import annotations

import csv
import itertools
import json

import numpy as np
import pytest

from mononav_core.config import resolve_config
from mononav_core.errors import MonoNavError
from mononav_core.loop import OUTCOMES, check_compatibility
from mononav_core.plugins import SECTION_KIND, PluginRegistry
from mononav_core.runner import execute_run

REGISTRY = PluginRegistry()
SECTIONS = ("vehicle", "depth", "map", "planner")
EPISODE = {"max_time_s": 8.0, "warm_start_plans": 2}


def _load(kind, name):
    try:
        cls = REGISTRY.load(kind, name)
    except MonoNavError as exc:
        return None, f"plugin {name} is broken: {exc}"
    try:
        params = cls.combination_test_params()
    except Exception as exc:  # a failure to prepare is a test failure, not a skip
        params = {"__prepare_error__": f"{name}.combination_test_params() failed: {type(exc).__name__}: {exc}"}
    return cls, params


def _combinations():
    names = {s: REGISTRY.names(SECTION_KIND[s]) for s in SECTIONS}
    for combo in itertools.product(*(names[s] for s in SECTIONS)):
        ids = "-".join(combo)
        loaded = {s: _load(SECTION_KIND[s], n) for s, n in zip(SECTIONS, combo)}
        reasons = [f"{s} {n}: {p}" for (s, (c, p)), n in zip(loaded.items(), combo) if isinstance(p, str)]
        if not reasons:
            reasons = check_compatibility({s: c for s, (c, _) in loaded.items()})
        marks = [pytest.mark.skip(reason=reasons[0])] if reasons else []
        yield pytest.param(dict(zip(SECTIONS, combo)), loaded, marks=marks, id=ids)


@pytest.mark.slow
@pytest.mark.parametrize("names,loaded", list(_combinations()))
def test_combination_episode(names, loaded, tmp_path):
    for section in SECTIONS:
        if "__prepare_error__" in loaded[section][1]:
            pytest.fail(loaded[section][1]["__prepare_error__"])
    data = {"seed": 7, "run": dict(EPISODE), "output": {"dir": str(tmp_path)}}
    for section in SECTIONS:
        data[section] = {"type": names[section], **loaded[section][1]}
    config = resolve_config(data, REGISTRY, source="<combination>", config_dir=tmp_path)
    out = tmp_path / "run"
    summary, run = execute_run(config, REGISTRY, out)

    assert summary["outcome"] in OUTCOMES
    assert summary["outcome"] not in ("error", "interrupted"), summary.get("error")
    assert summary["frames"] > 0 and summary["replans"] >= 1
    assert summary["map"]["occupied_cells"] > 0, "the map stayed empty"
    # The summary agrees with the files next to it.
    saved = json.loads((out / "summary.json").read_text())
    assert saved["outcome"] == summary["outcome"] and saved["frames"] == summary["frames"]
    with open(out / "frames.csv") as f:
        assert len(list(csv.DictReader(f))) == summary["frames"]
    with open(out / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len([r for r in rows if r["event"] not in ("hover", "land")]) == summary["steps"]
    assert [r["event"] for r in rows[-2:]] == (["land"] if summary["outcome"] == "collision" else ["hover", "land"])[-2:]
    assert summary["landing"]["landed"], summary["landing"]
    if summary["sim_time_s"] is not None:
        longest_plan = 5.0
        assert summary["sim_time_s"] <= EPISODE["max_time_s"] + longest_plan
    if summary["progress_to_goal"] is not None:
        assert summary["progress_to_goal"] <= 1.0
    if summary["outcome"] == "goal_reached":
        est = np.array(summary["final_estimated_world_m"])
        assert np.linalg.norm(est - np.array(summary["goal_world_m"])) <= config.run.goal_tolerance_m + 1e-6
    if summary["outcome"] == "collision":
        assert summary["collisions"] == 1 and summary["collision_point_world_m"] is not None
    else:
        assert summary["collisions"] == 0
    assert (out / "top_down.png").exists() and summary.get("artifact_errors") is None, summary.get("artifact_errors")
