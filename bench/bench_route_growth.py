"""The default planner's replan along a synthetic episode whose map grows from 1e4 to 1e6 cells.

    python bench/bench_route_growth.py                       # 160 replans, 1e4 -> 1e6 occupied voxels
    python bench/bench_route_growth.py --steps 60 --final 200000

The episode: a hallway along x (2.5 m wide, walls one voxel thick from 0.1 to 2.2 m, a 1.2 m box
against alternating walls every 4 m), voxel 3/64 m, an occupancy map. The vehicle advances 0.5 m
per replan along the hallway's axis at 0.4 m; each replan the map first receives what a camera
looking ahead would add: the walls and boxes up to 4 m ahead (occupied) and the hallway's inside
around the flight height up to there (observed free). The goal is 8 m ahead, past what is
observed, so every replan computes the route (to the frontier). Meanwhile the rest of the map
grows geometrically, 30 m to the side (other hallways explored before), so that the map holds
1e4 cells at the first replan and ``--final`` at the last: the route's box, its obstacles and the
changes inside it are the same at every replan, only the map's size grows.

Cells enter the map through the occupancy map's own update (``_apply``, what ``integrate`` calls
after ray casting, with the hit and miss log-odds), so every change reaches the clearance field
and the route's change log as in a flight. Each replan, after an untimed plan that brings the
map's own lazy clearance field up to date (a map cost, paid by whichever plans first), two fresh
``horizon`` planners (the defaults, c 0.5 m; fresh, so each computes the route: the default
recomputes it every third replan) plan, in alternating order: one with the planar obstacle cache,
one with the full scan of ``occupied_points()`` (the way before it). Their plans are compared;
replan CPU times are binned by map size (first and last fifth of the replans) and their median
and 95th percentile compared: the goal is growth <= 1.3x.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from mononav_core.interfaces import Context
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan
from mononav_maps.occupancy import OccupancyMap
from mononav_maps.synthetic import hallway_points
from mononav_planners.horizon import HorizonPlanner
from route_compare import full_scan_route, same_plan

VOXEL = 3.0 / 64.0
HALF_WIDTH_M = 1.25
SEE_AHEAD_M = 4.0
STEP_M = 0.5
GOAL_AHEAD_M = 8.0
HEIGHT_M = 0.4
START_X_M = 2.0
FILLER_Y_M = 30.0


class GrowingMap(OccupancyMap):
    """An occupancy map fed cells directly (no ray casting), through its own update."""

    def add(self, occupied: np.ndarray, free: np.ndarray) -> None:
        occupied = np.unique(occupied, axis=0)
        if len(free):
            free = np.unique(free, axis=0)
            from mononav_maps.blockstore import pack

            free = free[~np.isin(pack(free), pack(occupied))]
        cells = np.concatenate([occupied, free]).astype(np.int64)
        if not len(cells):
            return
        delta = np.full(len(cells), self._l_miss, dtype=np.int32)
        delta[:len(occupied)] = self._l_hit
        index = self._frames_integrated + 1
        self._apply(cells, delta, +1, index, born_before=None)
        self._frames_integrated = index


def _box_cells(lo_m, hi_m) -> np.ndarray:
    lo = np.ceil(np.asarray(lo_m) / VOXEL).astype(int)
    hi = np.floor(np.asarray(hi_m) / VOXEL).astype(int)
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def hallway_slice(x0_m: float, x1_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, free) cells of the hallway for x in (x0, x1]."""
    xs = np.arange(int(np.floor(x0_m / VOXEL)) + 1, int(np.floor(x1_m / VOXEL)) + 1)
    if not len(xs):
        return np.zeros((0, 3), np.int64), np.zeros((0, 3), np.int64)
    zs = np.arange(int(np.ceil(0.10 / VOXEL)), int(np.floor(2.20 / VOXEL)) + 1)
    half = int(round(HALF_WIDTH_M / VOXEL))
    x, y, z = np.meshgrid(xs, np.array([-half, half]), zs, indexing="ij")
    walls = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    boxes = []
    for k in range(int(x0_m // 4.0), int(x1_m // 4.0) + 1):
        bx = 4.0 * k + 3.0
        side = 1.0 if k % 2 == 0 else -1.0
        y_lo, y_hi = sorted((side * 0.75, side * (HALF_WIDTH_M - VOXEL)))
        b = _box_cells((bx, y_lo, 0.10), (bx + 0.5, y_hi, 1.30))
        boxes.append(b[(b[:, 0] > xs[0] - 1) & (b[:, 0] <= xs[-1])])
    occupied = np.concatenate([walls, *boxes])
    fy = np.arange(-half + 1, half)
    fz = np.arange(int(np.floor(0.2 / VOXEL)), int(np.ceil(0.7 / VOXEL)) + 1)
    x, y, z = np.meshgrid(xs, fy, fz, indexing="ij")
    free = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return occupied, free


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=160, help="replans (0.5 m apart)")
    parser.add_argument("--first", type=int, default=10_000, help="occupied cells at the first replan (at least the hallway's)")
    parser.add_argument("--final", type=int, default=1_000_000, help="occupied cells at the last replan")
    args = parser.parse_args()
    if args.steps < 10:
        raise SystemExit(f"--steps: expected at least 10, got {args.steps}")

    m = GrowingMap(OccupancyMap.Params(voxel_size_m=VOXEL, max_blocks=1_000_000))
    filler = np.rint(hallway_points(args.final, VOXEL) / VOXEL).astype(np.int64) + np.array([0, int(FILLER_Y_M / VOXEL), 0])
    used, hall = 0, 0
    seen_x = 0.0
    rows = []  # (occupied, CPU new, CPU old, wall new, wall old, route computed, same plan, guidance)
    for k in range(args.steps):
        x = START_X_M + STEP_M * k
        occupied, free = hallway_slice(seen_x, x + SEE_AHEAD_M)
        seen_x = x + SEE_AHEAD_M
        m.add(occupied, free)
        hall += len(occupied)  # the slices are disjoint
        want = args.first * (args.final / args.first) ** (k / (args.steps - 1))
        extra = int(max(0, min(len(filler), want - hall) - used))
        if extra:
            m.add(filler[used:used + extra], np.zeros((0, 3), np.int64))
            used += extra
        state = state_at(x, 0.0, HEIGHT_M)
        goal = np.array([x + GOAL_AHEAD_M, 0.0, HEIGHT_M])
        # The map's own lazy update (its clearance field, after this replan's changes) is paid
        # by whichever plans first: an untimed plan with the full scan pays it here, so that
        # each timed plan pays its own work only (the cache's tile updates included).
        with full_scan_route():
            HorizonPlanner(None, Context()).plan(state, goal, m)
        times = {}
        results = {}
        order = ("new", "old") if k % 2 == 0 else ("old", "new")
        for name in order:
            planner = HorizonPlanner(None, Context())  # fresh: the route is computed at every replan
            with full_scan_route() if name == "old" else contextlib.nullcontext():
                c0, w0 = time.process_time(), time.perf_counter()
                results[name] = planner.plan(state, goal, m)
                times[name] = (time.process_time() - c0, time.perf_counter() - w0)
        r = results["new"]
        info = r.info if isinstance(r, Plan) else {}
        rows.append((hall + used, times["new"][0], times["old"][0], times["new"][1], times["old"][1],
                     bool(info.get("route_computed")), same_plan(results["new"], results["old"]),
                     info.get("guidance") if isinstance(r, Plan) else f"Stop: {r.reason}"))
    n = np.array([r[0] for r in rows])
    cpu_new, cpu_old = np.array([r[1] for r in rows]) * 1e3, np.array([r[2] for r in rows]) * 1e3
    routed = sum(r[5] for r in rows)
    same = sum(r[6] for r in rows)
    kinds = sorted({r[7] for r in rows})
    print(f"{len(rows)} replans, map {n[0]} -> {n[-1]} occupied cells ({m.occupied_points().shape[0]} at the end),"
          f" route computed at {routed}, guidance {', '.join(kinds)}; same plan from both: {same}/{len(rows)}")
    fifth = max(2, len(rows) // 5)
    bins = {"first": slice(0, fifth), "last": slice(len(rows) - fifth, len(rows))}
    stats = {}
    for name, sl in bins.items():
        stats[name] = [f(a[sl]) for a in (cpu_new, cpu_old) for f in (np.median, lambda v: np.percentile(v, 95))]
        print(f"  {name} fifth ({n[sl][0]}-{n[sl][-1]} cells, {len(n[sl])} replans), CPU ms:"
              f" cache median {stats[name][0]:.1f} p95 {stats[name][1]:.1f} | full scan median {stats[name][2]:.1f}"
              f" p95 {stats[name][3]:.1f} | full scan / cache x{stats[name][2] / stats[name][0]:.2f}")
    f, l = stats["first"], stats["last"]
    print(f"growth first -> last fifth (goal <= 1.3): cache median x{l[0] / f[0]:.2f}, p95 x{l[1] / f[1]:.2f};"
          f" full scan median x{l[2] / f[2]:.2f}, p95 x{l[3] / f[3]:.2f}")


if __name__ == "__main__":
    main()
