"""Does a depth envelope make the collision monitor over-estimate the free length along the path?

Flies episodes with the monitor watching but never acting (the flight is that of the monitor
off), and before each setpoint evaluates, on the same frames and setpoint, the monitor's depth
check with the true depth (k = 1: what the body really has) and with the network's readings at
each envelope factor k of ``--k``. Per k it counts the checks where the truth finds a conflict
within the stop or slowdown reach and the readings at k find none or a longer free length (the
clearance along the path over-estimated), and the checks where k intervenes with the truth clear
(the cost: a slowdown or stop the truth does not call for).

    python bench/monitor_free_length.py configs/sim-compact.yaml --seeds 1000 --k 1.5 --k 1.8 --k 2.3632
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from mononav_core import collision_monitor as cm
from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

FAMILIES = ["straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway", "open-hall-columns"]


class Shadows:
    """Patches CollisionMonitor for the episodes: the run's monitor keeps shadow monitors (the
    truth, and the readings at each k) fed with the same frames and history, and never acts."""

    def __init__(self, ks: list[float]):
        self.ks = ks
        self.rows: list[tuple[float, ...]] = []  # per check: (truth zone code, truth free, then per k: zone code, free)
        self._orig = {n: getattr(cm.CollisionMonitor, n) for n in ("add_frame", "check")}
        me = self

        def add_frame(mon, record, now_s):
            if getattr(mon, "_shadow", False):
                return me._orig["add_frame"](mon, record, now_s)
            if not hasattr(mon, "_shadows"):
                base = {"use_map": False, "crawl_s": None, "depth_near_knee_m": 0.0}
                mon._shadows = [cm.CollisionMonitor(mon.settings.model_copy(update={**base, "depth_near_factor": k}),
                                                    mon.T_body_camera, mon.max_duration_s) for k in [1.0, *me.ks]]
                for s in mon._shadows:
                    s._shadow = True
            truth = tuple(replace(d, depth_m=v.ground_truth_depth_m.astype(np.float32)) for v, d in zip(record.views, record.depths))
            for i, s in enumerate(mon._shadows):
                s.history = mon.history
                me._orig["add_frame"](s, replace(record, depths=truth) if i == 0 else record, now_s)

        def check(mon, setpoint, state, now_s, map_clearance=None, goal_world_m=None, who="planner"):
            if getattr(mon, "_shadow", False) or not hasattr(mon, "_shadows"):
                return cm.MonitorDecision(setpoint)
            row = []
            for s in mon._shadows:
                d, _ = s._zones(setpoint, state, now_s, None)
                code = 0 if d.zone is None else (1 if d.zone == cm.SLOWDOWN else 2)
                row += [code, math.inf if d.free_m is None else d.free_m]
            me.rows.append(tuple(row))
            return cm.MonitorDecision(setpoint)

        cm.CollisionMonitor.add_frame = add_frame
        cm.CollisionMonitor.check = check

    def close(self) -> None:
        for n, f in self._orig.items():
            setattr(cm.CollisionMonitor, n, f)

    def report(self) -> None:
        a = np.array(self.rows, dtype=np.float64)
        t_zone, t_free = a[:, 0], a[:, 1]
        moving = len(a)
        print(f"\n{moving} checks; the truth intervenes in {int((t_zone > 0).sum())} "
              f"(slowdown {int((t_zone == 1).sum())}, stop {int((t_zone == 2).sum())})")
        print("\n| k | truth intervenes, k does not | k's free length > truth's + 0.02 m (truth intervenes) | "
              "k weaker than the truth (stop vs slow) | k intervenes, truth clear |")
        print("|---|---|---|---|---|")
        for i, k in enumerate(self.ks):
            z, f = a[:, 2 + 2 * i], a[:, 3 + 2 * i]
            miss = (t_zone > 0) & (z == 0)
            longer = (t_zone > 0) & (f > t_free + 0.02)
            weaker = (t_zone > 0) & (z < t_zone)
            extra = (t_zone == 0) & (z > 0)
            print(f"| {k:g} | {int(miss.sum())} | {int(longer.sum())} | {int(weaker.sum())} | {int(extra.sum())} "
                  f"({extra.mean():.3f} of checks) |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--families", nargs="+", default=FAMILIES)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000])
    ap.add_argument("--max-time-s", type=float, default=30.0)
    ap.add_argument("--k", dest="ks", type=float, action="append", default=[])
    args = ap.parse_args()
    if min(args.seeds) < 1000:
        ap.error("seeds from 1000 up only (0-999 may have been trained on)")
    ks = args.ks or [1.5, 1.8, 2.3632]
    registry = PluginRegistry()
    shadows = Shadows(ks)
    try:
        for family in args.families:
            for seed in args.seeds:
                config = load_config(args.config, registry, overrides=[
                    *args.overrides, f"vehicle.world.family={family}", f"seed={seed}",
                    f"run.max_time_s={args.max_time_s}"])
                summary, _ = execute_run(config, registry, None, load_installed_hooks=False, ground_truth_views=True)
                print(f"flew {family} seed {seed}: {summary['outcome']}, min true clearance "
                      f"{summary['min_true_clearance_m']}", flush=True)
    finally:
        shadows.close()
    shadows.report()


if __name__ == "__main__":
    main()
