"""Planning time split into the map's lazy update and the planner's own work, one episode.

    python bench/plan_time_split.py configs/default.yaml t-intersection 0 run.max_time_s=20
    python bench/plan_time_split.py configs/paper.yaml t-intersection 0 run.max_time_s=20

The loop times ``planner.plan``, whose first map query brings the map's derived state up to date
(the TSDF's occupancy and clearance field are computed lazily): a cost of the map that every
planner pays. Here ``plan`` of ``horizon`` and ``primitives`` is wrapped: one clearance query
first (the map update, timed apart), then the planner (its own work). World: the family with 2
random obstacles and no fixed obstacle, as in benchmarks/standard.yaml. Prints medians and the
90th percentile of the planner's own time, the loop's median plan time, sim / wall time, sim /
CPU time (steadier under load; it counts every thread, so it is below sim / wall on an idle
multi-core machine) and the loop's per-frame stage timings.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run
from mononav_planners import horizon, primitives


def wrap(cls, timings: dict) -> None:
    """Time the map update (one clearance query) apart from the planner's own work."""
    original = cls.plan

    def plan(self, state, goal, map, *args, **kwargs):
        t0 = time.perf_counter()
        map.clearance(state.position_m[None])
        t1 = time.perf_counter()
        result = original(self, state, goal, map, *args, **kwargs)
        timings["sync"].append(t1 - t0)
        timings["own"].append(time.perf_counter() - t1)
        return result

    cls.plan = plan


def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit("usage: python bench/plan_time_split.py CONFIG FAMILY SEED [KEY=VALUE ...]")
    cfg, family, seed = sys.argv[1], sys.argv[2], sys.argv[3]
    timings = {"sync": [], "own": []}
    wrap(horizon.HorizonPlanner, timings)
    wrap(primitives.MotionPrimitivePlanner, timings)
    registry = PluginRegistry()
    sets = [f"vehicle.world.family={family}", "vehicle.world.random_obstacles=2", "vehicle.world.obstacles=[]",
            f"seed={seed}", *sys.argv[4:]]
    cpu0 = time.process_time()
    summary, _ = execute_run(load_config(cfg, registry, sets), registry, None)
    cpu_s = time.process_time() - cpu0  # steadier than wall time on a loaded machine (but counts all threads)
    own, sync = 1e3 * np.array(timings["own"]), 1e3 * np.array(timings["sync"])
    print(f"{cfg} {family} seed {seed}: {summary['outcome']}, {len(own)} replans | map update median {np.median(sync):.1f} ms"
          f" | planner own median {np.median(own):.1f} ms, p90 {np.percentile(own, 90):.1f} ms"
          f" | loop plan time median {summary['plan_time_median_ms']:.1f} ms"
          f" | sim {summary['sim_time_s']:.1f} s, wall {summary['wall_time_s']:.1f} s"
          f" (x{summary['sim_time_s'] / summary['wall_time_s']:.2f} real time; {summary['sim_time_s'] / cpu_s:.2f}"
          f" simulated s per CPU s of the whole process)")
    per_frame = summary.get("timings_ms") or {}
    if per_frame:
        print("  stage means (ms; plan per replan, the others per frame): " + ", ".join(f"{k.removesuffix('_ms')} {v:.1f}" for k, v in per_frame.items()))


if __name__ == "__main__":
    main()
