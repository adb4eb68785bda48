"""The route on a whole simulated episode: planar obstacle cache against the full scan, same plans?

    python bench/bench_route_episode.py configs/default.yaml open-hall-columns 0
    python bench/bench_route_episode.py configs/default.yaml t-intersection 3 run.max_time_s=30

Flies one episode of the config (world: the family with 2 random obstacles and no fixed one, as in
benchmarks/standard.yaml) with ``horizon``'s route wrapped: at every route computation both the
route from the map's planar obstacle cache (what the planner uses, and flies) and the route from
the full scan of ``map.occupied_points()`` (the way before the cache) are computed on the same map,
timed in CPU time, and compared cell for cell; a difference is counted and printed. The episode
therefore flies exactly as the planner does (the cached route), and its figures say what the full
scan would have cost on the same replans: a route replan with the full scan is estimated as the
replan's time minus the cached route plus the full scan. Prints, per fifth of the route
computations (by time; the map grows along the episode): occupied cells, route ms (cache, full
scan) and replan ms (median and 95th percentile).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run
from mononav_planners import horizon as horizon_module
from mononav_planners.route import plan_route
from route_compare import same_route

def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit("usage: python bench/bench_route_episode.py CONFIG FAMILY SEED [KEY=VALUE ...]")
    cfg, family, seed = sys.argv[1], sys.argv[2], sys.argv[3]
    routes = []  # (occupied cells, cached s, full scan s, same, CPU s not the planner's)
    replans = []  # (planner s, route computed, index into routes or -1)

    def wrapped(map_backend, *args, **kwargs):
        c0 = time.process_time()
        new = plan_route(map_backend, *args, **kwargs)
        c1 = time.process_time()
        old = plan_route(map_backend, *args, full_scan=True, **kwargs)
        c2 = time.process_time()
        count = len(map_backend.occupied_points())
        # What the planner's time must not include: the full scan, the comparison, the count.
        routes.append((count, c1 - c0, c2 - c1, same_route(new, old), time.process_time() - c1))
        return new

    original_plan = horizon_module.HorizonPlanner.plan

    def plan(self, state, goal, map, *args, **kwargs):
        n = len(routes)
        c0 = time.process_time()
        result = original_plan(self, state, goal, map, *args, **kwargs)
        spent = time.process_time() - c0
        if len(routes) > n:  # the full scan ran inside: leave it out of the planner's time
            spent -= routes[-1][4]
            replans.append((spent, len(routes) - 1))
        else:
            replans.append((spent, -1))
        return result

    horizon_module.plan_route = wrapped
    horizon_module.HorizonPlanner.plan = plan
    registry = PluginRegistry()
    sets = [f"vehicle.world.family={family}", "vehicle.world.random_obstacles=2", "vehicle.world.obstacles=[]",
            f"seed={seed}", *sys.argv[4:]]
    summary, _ = execute_run(load_config(cfg, registry, sets), registry, None)
    if not routes:
        print(f"{cfg} {family} seed {seed}: {summary['outcome']}, {len(replans)} replans, no route computed"
              " (the line to the goal was always open)")
        return
    occ = np.array([r[0] for r in routes])
    new_ms, old_ms = 1e3 * np.array([r[1] for r in routes]), 1e3 * np.array([r[2] for r in routes])
    differ = sum(not r[3] for r in routes)
    print(f"{cfg} {family} seed {seed}: {summary['outcome']}, {len(replans)} replans, {len(routes)} route computations,"
          f" map {occ[0]} -> {occ[-1]} occupied cells; routes differing between cache and full scan: {differ}")
    # Replans that computed a route: their time with the cache, and with the full scan instead.
    with_route = [(s, i) for s, i in replans if i >= 0]
    rep_new = 1e3 * np.array([s for s, _ in with_route])
    rep_old = rep_new - new_ms[[i for _, i in with_route]] + old_ms[[i for _, i in with_route]]
    all_new = 1e3 * np.array([s for s, _ in replans])
    k = max(1, len(routes) // 5)
    for name, sl in (("first", slice(0, k)), ("last", slice(len(routes) - k, len(routes)))):
        print(f"  {name} fifth of the route computations ({occ[sl][0]}-{occ[sl][-1]} cells): route CPU median"
              f" {np.median(new_ms[sl]):.1f} ms cache / {np.median(old_ms[sl]):.1f} ms full scan;"
              f" replans with a route median {np.median(rep_new[sl]):.1f} / {np.median(rep_old[sl]):.1f} ms,"
              f" p95 {np.percentile(rep_new[sl], 95):.1f} / {np.percentile(rep_old[sl], 95):.1f} ms")
    f, l = slice(0, k), slice(len(routes) - k, len(routes))
    print(f"growth first -> last fifth: route x{np.median(new_ms[l]) / np.median(new_ms[f]):.2f} cache,"
          f" x{np.median(old_ms[l]) / np.median(old_ms[f]):.2f} full scan; replans with a route: median"
          f" x{np.median(rep_new[l]) / np.median(rep_new[f]):.2f} / x{np.median(rep_old[l]) / np.median(rep_old[f]):.2f},"
          f" p95 x{np.percentile(rep_new[l], 95) / np.percentile(rep_new[f], 95):.2f}"
          f" / x{np.percentile(rep_old[l], 95) / np.percentile(rep_old[f], 95):.2f}")
    print(f"all replans (CPU, cache): median {np.median(all_new):.1f} ms, p95 {np.percentile(all_new, 95):.1f} ms")


if __name__ == "__main__":
    main()
