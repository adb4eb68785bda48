"""Every installed plugin combination flies a short episode and keeps the run invariants.

Combinations are built from the plugins installed in this environment (entry points), so a
third-party plugin installed next to ours is covered too; the helper is the one a third party
uses for its own plugin (``mononav_core.testing.combinations``): a plugin says why it cannot
take part (``combination_test_params`` returning a reason) and combinations whose requirements
the vehicle does not provide are skipped with that reason.

Vehicles on the wall clock (a class that keeps the base ``Vehicle.is_simulated`` and
``commands_ignored``, i.e. neither simulated nor playback: the MAVLink vehicle against its
autopilot stand-in, real MAVLink over 127.0.0.1) fly each episode in real seconds. They fly a
covering subset instead of the full product: every installed depth estimator, map and planner
at least once with each such vehicle (greedy set cover over the runnable combinations, in the
helper's order; a skipped one is listed for a value nothing runnable covers, with its reason).
Their episodes estimate depth in the loop's thread (``run.pipelined_depth: off``): each observed
frame is estimated and fused before the next plan and before any watchdog can end the episode,
so the invariants ``run_combination`` asserts (frames, a replan, a non-empty map, the hover and
land ending) hold however loaded the machine is. The pipelined path on MAVLink is flown by
plugins/vehicles/tests/test_mavlink_run.py.

Recoveries: each installed one with every installed planner and map (the helper's
``recovery_combination_params``), flown by the simulator with exact depth in a 5 m dead end where
every planner stops, so the recovery is asked; the invariants are the same plus that it was.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from mononav_core.interfaces import DepthEstimator, Recovery, Vehicle
from mononav_core.plugins import PluginRegistry
from mononav_core.types import DepthImage
from mononav_core.testing.combinations import (EPISODE, RECOVERY_EPISODE, combination_params,
                                                recovery_combination_params, run_combination)

#: The run section of a wall-clock vehicle's episode (see the module docstring).
WALL_CLOCK_EPISODE = {**EPISODE, "pipelined_depth": "off"}
OTHER_SECTIONS = ("depth", "map", "planner")


def _wall_clock(combo, registry) -> bool:
    cls = registry.load("vehicles", combo.names["vehicle"])
    return cls.is_simulated is Vehicle.is_simulated and cls.commands_ignored is Vehicle.commands_ignored


def _skipped(param) -> bool:
    return any(mark.name == "skip" for mark in param.marks)


def selected_params(registry=None) -> list:
    """The full product for simulated and playback vehicles; a covering subset per wall-clock one."""
    registry = registry if registry is not None else PluginRegistry()
    params = combination_params(registry)
    out, by_vehicle = [], {}
    for param in params:
        combo = param.values[0]
        if combo.prepare_errors or not _wall_clock(combo, registry):
            out.append(param)  # a failure to prepare stays a failure, never dropped from the selection
        else:
            by_vehicle.setdefault(combo.names["vehicle"], []).append(param)
    for candidates in by_vehicle.values():
        values = lambda p: {(s, p.values[0].names[s]) for s in OTHER_SECTIONS}  # noqa: E731
        wanted = set().union(*(values(p) for p in candidates))
        runnable = [p for p in candidates if not _skipped(p)]
        while runnable:
            best = max(runnable, key=lambda p: len(values(p) & wanted))  # first of the best, in order
            if not values(best) & wanted:
                break
            out.append(best)
            wanted -= values(best)
            runnable.remove(best)
        for p in candidates:  # say why what is left is not covered
            if _skipped(p) and values(p) & wanted:
                out.append(p)
                wanted -= values(p)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("combo", selected_params())
def test_combination_episode(combo, tmp_path):
    registry = combo.registry if combo.registry is not None else PluginRegistry()
    episode = WALL_CLOCK_EPISODE if not combo.prepare_errors and _wall_clock(combo, registry) else None
    run_combination(combo, tmp_path, episode=episode)


def test_wall_clock_vehicles_fly_every_other_plugin_at_least_once():
    """The selection itself: each wall-clock vehicle meets every installed depth estimator, map
    and planner in a runnable or a skipped (with its reason) combination; simulated vehicles
    keep the full product."""
    registry = PluginRegistry()
    every = combination_params(registry)
    chosen = {p.values[0].id for p in selected_params(registry)}
    vehicles = {p.values[0].names["vehicle"] for p in every}
    for vehicle in vehicles:
        mine = [p for p in every if p.values[0].names["vehicle"] == vehicle]
        if not _wall_clock(mine[0].values[0], registry):
            assert all(p.values[0].id in chosen for p in mine), vehicle
            continue
        picked = [p for p in mine if p.values[0].id in chosen]
        for section in OTHER_SECTIONS:
            assert {p.values[0].names[section] for p in picked} == {p.values[0].names[section] for p in mine}, (
                vehicle, section)
        assert len(picked) < len(mine) or len(mine) == 1
    assert "mavlink" in vehicles, "the MAVLink vehicle is installed (plugins/vehicles[mavlink])"
    assert not _wall_clock(next(p for p in every if p.values[0].names["vehicle"] == "sim").values[0], registry)
    assert _wall_clock(next(p for p in every if p.values[0].names["vehicle"] == "mavlink").values[0], registry)


class _SlowDepth(DepthEstimator):
    """A wall 3 m ahead, 2.5 s per estimate: slower than the loop's 2 s frame watchdog
    (``run.frame_timeout_s``) and the MAVLink vehicle's 1 s camera timeout."""

    def estimate(self, view, history=()):
        time.sleep(2.5)
        return DepthImage(np.full(view.camera.shape, 3.0, np.float32), view.camera)


@pytest.mark.slow
def test_wall_clock_episode_keeps_the_invariants_when_depth_is_slower_than_the_watchdogs(tmp_path):
    """What a loaded machine does to a wall-clock episode, made certain: every estimate takes
    longer than the watchdogs' limits. The episode still fuses frames, replans and ends hovering
    and landed, and no watchdog ends it (each frame is fused before the next check)."""
    registry = PluginRegistry()
    registry.register("depth", "slow-depth", _SlowDepth)
    (param,) = combination_params(registry, fixed={"vehicle": "mavlink", "depth": "slow-depth", "map": "occupancy",
                                                   "planner": "primitives"})
    combo = param.values[0]
    assert _wall_clock(combo, registry)
    summary = run_combination(combo, tmp_path, episode=WALL_CLOCK_EPISODE)
    assert summary["frames"] >= 2, summary["frames"]
    assert not summary["reason"].startswith("blind flight"), summary["reason"]
    assert "camera" not in summary["reason"], summary["reason"]


# -- recoveries ------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("combo", recovery_combination_params())
def test_recovery_combination_episode(combo, tmp_path):
    """Each installed recovery with every planner and map, in a dead end where every planner
    stops: the run invariants hold and the recovery was asked (flown, or exhausted)."""
    run_combination(combo, tmp_path, episode=RECOVERY_EPISODE)


def test_every_recovery_meets_every_planner_and_map():
    """The selection: the full product of installed recoveries, planners and maps; a recovery
    whose ``requires`` nothing provides is skipped with the assembly's reason, not dropped."""
    registry = PluginRegistry()
    params = recovery_combination_params(registry)
    got = {(p.values[0].recoveries, p.values[0].names["planner"], p.values[0].names["map"]) for p in params}
    want = {((r,), pl, m) for r in registry.names("recoveries") for pl in registry.names("planners")
            for m in registry.names("maps")}
    assert got == want and len(params) == len(want)
    assert {"back-off", "escape-margin", "yaw-scan"} <= {p.values[0].recoveries[0] for p in params}
    assert not [p.id for p in params if _skipped(p)]

    class NeedsLabels(Recovery):
        requires = frozenset({"semantic_labels"})

        def attempt(self, request):
            return None

    registry.register("recoveries", "needs-labels", NeedsLabels)
    (param,) = recovery_combination_params(registry, fixed={"recovery": "needs-labels", "planner": "primitives",
                                                            "map": "tsdf"})
    assert param.id == "sim-oracle-tsdf-primitives+needs-labels"
    (reason,) = [m.kwargs["reason"] for m in param.marks if m.name == "skip"]
    assert reason.startswith("recoveries[0] (needs-labels): recovery requires 'semantic_labels'"), reason
