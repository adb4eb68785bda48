"""Cross-plugin combination tests: every installed plugin flies a short episode with every other.

A third party runs its plugin against every installed one with two lines::

    import pytest
    from mononav_core.testing.combinations import combination_params, run_combination

    @pytest.mark.parametrize("combo", combination_params(fixed={"planner": "creep"}))
    def test_creep_with_everything(combo, tmp_path):
        run_combination(combo, tmp_path)

``combination_params`` builds one pytest parameter per combination of the installed (and
enabled) vehicles, depth estimators, maps and planners (``fixed`` pins sections to one plugin;
``registry`` may hold in-process registrations of a plugin not installed yet). A plugin that
cannot take part says why (``combination_test_params`` returning a string: a robot, weights,
a recording), and combinations whose requirements the vehicle does not provide are skipped
with that reason. ``run_combination`` flies the episode and asserts the run invariants every
plugin must keep: a known outcome other than error, frames and replans, a non-empty map, a
summary that agrees with the files beside it, the hover-then-land ending, and no artifact
errors.

Recoveries take part through ``recovery_combination_params``: each installed recovery with every
planner and map it can be combined with (its ``requires`` met), flown by the simulator with exact
depth in a dead end (:data:`RECOVERY_BASE`), where every planner stops and the recoveries are
asked; ``run_combination`` then also asserts that they were (flown, or exhausted)::

    @pytest.mark.parametrize("combo", recovery_combination_params(fixed={"recovery": "look-left"}))
    def test_look_left_with_every_planner_and_map(combo, tmp_path):
        run_combination(combo, tmp_path, episode=RECOVERY_EPISODE)
"""

from __future__ import annotations

import csv
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import pytest

from ..errors import MonoNavError
from ..outcomes import Outcome
from ..plugins import SECTION_KIND, PluginRegistry

__all__ = ["SECTIONS", "EPISODE", "RECOVERY_BASE", "RECOVERY_EPISODE", "Combination", "combination_params",
           "recovery_combination_params", "run_combination"]

SECTIONS = ("vehicle", "depth", "map", "planner")
#: The run section of every combination episode (short, with a warm start).
EPISODE = {"max_time_s": 8.0, "warm_start_plans": 2}
#: The longest plan a first-party planner flies (s): the episode may overrun max_time_s by it.
LONGEST_PLAN_S = 5.0
#: Vehicle and depth (name, params) of the recovery combinations: the simulator in a 5 m dead end
#: with exact depth, so that every planner stops within the episode and the recoveries are asked.
RECOVERY_BASE = {"vehicle": ("sim", {"world": {"family": "dead-end", "length_m": 5.0}}),
                 "depth": ("oracle", {"noise": "none"})}
#: The run section of a recovery combination's episode.
RECOVERY_EPISODE = {"max_time_s": 40.0, "warm_start_plans": 2}


@dataclass(frozen=True)
class Combination:
    """One combination: the plugin name per section and the params each contributes."""

    names: Mapping[str, str]
    params: Mapping[str, dict[str, Any]] = field(default_factory=dict)
    registry: Optional[PluginRegistry] = field(default=None, compare=False, repr=False)
    prepare_errors: tuple[str, ...] = ()
    recoveries: tuple[str, ...] = ()  # the run's recoveries section, in order (names; their defaults)

    @property
    def id(self) -> str:
        return "-".join(self.names[s] for s in SECTIONS) + "".join(f"+{r}" for r in self.recoveries)


def _load(registry: PluginRegistry, kind: str, name: str) -> Any:
    try:
        cls = registry.load(kind, name)
    except MonoNavError as exc:
        return None, f"plugin {name} is broken: {exc}"
    try:
        return cls, cls.combination_test_params()
    except Exception as exc:  # a failure to prepare is a test failure, not a skip
        return cls, {"__prepare_error__": f"{name}.combination_test_params() failed: {type(exc).__name__}: {exc}"}


def combination_params(registry: Optional[PluginRegistry] = None, fixed: Optional[Mapping[str, str]] = None) -> list[Any]:
    """``pytest.param(Combination, id=...)`` for every combination (skip marks carry the reason)."""
    from ..assembly import check_compatibility

    registry = registry if registry is not None else PluginRegistry()
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(SECTIONS)
    if unknown:
        raise ValueError(f"fixed: unknown sections {sorted(unknown)}; expected some of {SECTIONS}")
    names = {s: [fixed[s]] if s in fixed else registry.names(SECTION_KIND[s]) for s in SECTIONS}
    out = []
    for combo in itertools.product(*(names[s] for s in SECTIONS)):
        loaded = {s: _load(registry, SECTION_KIND[s], n) for s, n in zip(SECTIONS, combo)}
        reasons = [f"{s} {n}: {p}" for (s, (c, p)), n in zip(loaded.items(), combo) if isinstance(p, str)]
        if not reasons:
            reasons = check_compatibility({s: c for s, (c, _) in loaded.items()})
        errors = tuple(p["__prepare_error__"] for _, p in loaded.values() if isinstance(p, dict) and "__prepare_error__" in p)
        params = {s: (p if isinstance(p, dict) and "__prepare_error__" not in p else {}) for s, (_, p) in loaded.items()}
        c = Combination(dict(zip(SECTIONS, combo)), params, registry, errors)
        marks = [pytest.mark.skip(reason=reasons[0])] if reasons else []
        out.append(pytest.param(c, marks=marks, id=c.id))
    return out


def recovery_combination_params(registry: Optional[PluginRegistry] = None, fixed: Optional[Mapping[str, str]] = None,
                                base: Optional[Mapping[str, tuple[Any, ...]]] = None) -> list[Any]:
    """``pytest.param(Combination, id=...)`` for every installed recovery with every planner and
    map (``fixed``: pin ``recovery``, ``planner`` or ``map`` to one name), flown by ``base``'s
    vehicle and depth estimator (default :data:`RECOVERY_BASE`); a combination whose components do
    not fit (a recovery's ``requires``, a planner's) is skipped with the reason."""
    from ..assembly import check_compatibility
    from ..episode.recovery import recovery_problems

    registry = registry if registry is not None else PluginRegistry()
    fixed = dict(fixed or {})
    unknown = set(fixed) - {"recovery", "planner", "map"}
    if unknown:
        raise ValueError(f"fixed: unknown keys {sorted(unknown)}; expected some of recovery, planner, map")
    base = dict(RECOVERY_BASE if base is None else base)
    pick = {"recovery": "recoveries", "planner": "planners", "map": "maps"}
    names = {k: [fixed[k]] if k in fixed else registry.names(kind) for k, kind in pick.items()}
    out = []
    for recovery, planner, map_name in itertools.product(names["recovery"], names["planner"], names["map"]):
        chosen = {"vehicle": base["vehicle"][0], "depth": base["depth"][0], "map": map_name, "planner": planner}
        loaded = {s: _load(registry, SECTION_KIND[s], n) for s, n in chosen.items()}
        rec_cls, rec_params = _load(registry, "recoveries", recovery)
        reasons = [f"{s} {chosen[s]}: {p}" for s, (c, p) in loaded.items() if isinstance(p, str)]
        if isinstance(rec_params, str):
            reasons.append(f"recovery {recovery}: {rec_params}")
        if not reasons:
            classes = {s: c for s, (c, _) in loaded.items()}
            reasons = check_compatibility(classes) or recovery_problems([("recoveries[0]", recovery, rec_cls)], classes,
                                                                        chosen)
        errors = tuple(p["__prepare_error__"] for _, p in [*loaded.values(), (rec_cls, rec_params)]
                       if isinstance(p, dict) and "__prepare_error__" in p)
        params = {s: (p if isinstance(p, dict) and "__prepare_error__" not in p else {}) for s, (_, p) in loaded.items()}
        for s in ("vehicle", "depth"):
            params[s] = {**params[s], **base[s][1]}
        c = Combination(chosen, params, registry, errors, recoveries=(recovery,))
        marks = [pytest.mark.skip(reason=reasons[0])] if reasons else []
        out.append(pytest.param(c, marks=marks, id=c.id))
    return out


def run_combination(combo: Combination, folder: Path, seed: int = 7, episode: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """Fly ``combo`` for a short episode in ``folder``; assert the run invariants; the summary."""
    from ..config import resolve_config
    from ..runner import execute_run

    if combo.prepare_errors:
        pytest.fail(combo.prepare_errors[0])
    registry = combo.registry if combo.registry is not None else PluginRegistry()
    folder = Path(folder)
    run_section = dict(EPISODE if episode is None else episode)
    data = {"seed": seed, "run": run_section, "output": {"dir": str(folder)}}
    for section in SECTIONS:
        data[section] = {"type": combo.names[section], **combo.params.get(section, {})}
    if combo.recoveries:
        data["recoveries"] = [{"type": name} for name in combo.recoveries]
    config = resolve_config(data, registry, source=f"<combination {combo.id}>", config_dir=folder)
    out = folder / "run"
    summary, _ = execute_run(config, registry, out)

    outcomes = {o.value for o in Outcome}
    assert summary["outcome"] in outcomes
    assert summary["outcome"] not in ("error", "interrupted"), summary.get("error")
    assert summary["frames"] > 0 and summary["replans"] >= 1
    # Fusion wrote into the map: occupied cells, or known (seen) ones when the episode ended after
    # a few frames (the collision monitor stops a tiny random depth network's near readings at once).
    map_stats = summary["map"]
    assert map_stats.get("occupied_cells", 0) > 0 or map_stats.get("known_cells", 0) > 0, "the map stayed empty"
    # The summary agrees with the files next to it.
    saved = json.loads((out / "summary.json").read_text())
    assert saved["outcome"] == summary["outcome"] and saved["frames"] == summary["frames"]
    with open(out / "frames.csv") as f:
        assert len(list(csv.DictReader(f))) == summary["frames"]
    with open(out / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len([r for r in rows if r["event"] not in ("hover", "land")]) == summary["steps"]
    ending = ["land"] if summary["outcome"] == "collision" else ["hover", "land"]
    assert [r["event"] for r in rows[-len(ending):]] == ending, [r["event"] for r in rows[-3:]]
    assert summary["landing"]["landed"], summary["landing"]
    if summary["sim_time_s"] is not None and "max_time_s" in run_section:
        assert summary["sim_time_s"] <= run_section["max_time_s"] + LONGEST_PLAN_S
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
    if combo.recoveries:
        # The recoveries were asked: one flew, or the loop ran out of them (none applied counts).
        assert summary["plugins"]["recoveries"] == list(combo.recoveries)
        flown = sum(summary["recoveries"].values())
        assert flown > 0 or summary["stop_code"] == "recoveries_exhausted", (summary["outcome"], summary["reason"])
        assert {r["recovery"] for r in summary["recovery_log"]} <= set(combo.recoveries)
    return summary
