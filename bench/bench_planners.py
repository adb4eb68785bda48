"""Planner benchmark: planning time per replan vs map size, against the original's selection.

    python bench/bench_planners.py                 # 3e4, 1e5, 1e6 occupied voxels
    python bench/bench_planners.py --sizes 30000 100000 --repeats 20
    python bench/bench_planners.py --route-only --route-repeats 40   # the route rows alone

Scene (the same at every map size, so the figures vary with the map size alone): the occupancy
backend (plugins/maps) built directly from occupied cells shaped like a fused TSDF hallway (two
wall slabs 2.5 m apart and 7.5 m long, ``mononav_maps.synthetic.hallway_points``), voxel 3/64 m,
its inside observed (``known_box``: a sampling planner that stays in seen space has somewhere
to go). The map grows with copies of that hallway 30 m to the side, outside every planner's
search box. The vehicle is in the hallway at x = 1 m, 0.4 m up, the goal 6 m ahead, 0.5 m left.

Measured in the same process, per map size:
* ``primitives`` (paper-comparison: 11 primitives x 16 points, c 0.2 m): one batched clearance
  query + eq. (2); median and 90th percentile of wall time over repeats, then of CPU time (no
  preemption by other processes) and of wall time with Python's garbage collector paused, to
  attribute the tail; also with the exact fcl check;
* the baseline: the original's exhaustive selection, every trajectory point against every
  occupied voxel (numpy, chunked), then eq. (2); its choice is compared with ours;
* ``rrtstar`` (RRTstar, c 0.2 m, default budget: 10000 state checks, capped at 1 s) and RRTConnect
  (first solution); a row whose planner answered Stop says so (it would time a refusal);
* ``horizon`` (receding-horizon search over segment sequences, c 0.2 m, depth 2; a fresh planner
  per replan: no cached route, no stall count). The line to the goal is open in this scene, so it
  is guided by the straight distance and computes no route; the route through observed free
  space (``route.plan_route``, what it adds per replan when the line is blocked or unseen) is
  timed alone;
* the route against the way before its planar obstacle cache (``full_scan=True``: the box's
  obstacles from ``map.occupied_points()``, the whole map each replan), interleaved in one loop,
  and the two routes compared cell for cell;
* ``horizon + route``: the default planner's replan (c 0.2 m here, route every replan) toward a
  goal 9 m ahead, past the observed part of the hallway, so every replan computes the route (to
  the frontier); median and 95th percentile of CPU time (steadier than wall time on a loaded
  machine), cached against full scan interleaved, and the same plan asked of both.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import time

import numpy as np

from mononav_core.interfaces import Context
from mononav_core.testing.planners import state_at
from mononav_core.types import Plan
from mononav_planners.primitive_selection import select_primitive
from mononav_planners.primitives import MotionPrimitivePlanner, PrimitivesParams
from mononav_planners.horizon import HorizonParams, HorizonPlanner
from mononav_planners.route import plan_route
from mononav_planners.rrtstar import RRTStarParams, RRTStarPlanner
from route_compare import full_scan_route, same_plan, same_route

VOXEL = 3.0 / 64.0


HALLWAY_M = 7.5  # length of the planning scene
SCENE_WALL_VOXELS = 2  # thin scene walls, so the smallest map size is mostly the scene
FILLER_OFFSET_M = 30.0  # filler hallways lie this far to the side (outside every search box)


def build_map(n_occupied: int):
    """The scene hallway plus filler cells up to ``n_occupied``; returns (map, build s, scene cells)."""
    from mononav_maps.occupancy import OccupancyMap
    from mononav_maps.synthetic import hallway_points

    per_slice = int(np.sum(hallway_points(10_000, VOXEL, thickness_voxels=SCENE_WALL_VOXELS)[:, 0] == 0.0))  # cells per x
    scene_n = per_slice * int(round(HALLWAY_M / VOXEL))
    if n_occupied < scene_n:
        raise SystemExit(f"--sizes: {n_occupied} is smaller than the scene itself ({scene_n} occupied cells)")
    scene = hallway_points(scene_n, VOXEL, thickness_voxels=SCENE_WALL_VOXELS)
    filler = hallway_points(n_occupied - scene_n, VOXEL) + np.array([0.0, FILLER_OFFSET_M, 0.0])
    inside = (np.array([-0.5, -1.2, 0.1]), np.array([HALLWAY_M, 1.2, 1.0]))  # observed free space (2D planning at 0.4 m)
    params = OccupancyMap.Params(voxel_size_m=VOXEL)
    t0 = time.perf_counter()
    m = OccupancyMap.from_occupied_points(np.concatenate([scene, filler]), params, known_box=inside)
    return m, time.perf_counter() - t0, scene_n


def exhaustive_selection(paths: np.ndarray, occupied: np.ndarray, c: float, amplitudes, goal, chunk: int = 20000):
    """The original's way: distance from every trajectory point to every occupied voxel."""
    flat = paths.reshape(-1, 3)
    best = np.full(len(flat), np.inf)
    for start in range(0, len(occupied), chunk):
        block = occupied[start:start + chunk]
        d2 = ((flat[:, None, :] - block[None, :, :]) ** 2).sum(axis=2)
        best = np.minimum(best, d2.min(axis=1))
    clearance = np.sqrt(best).reshape(paths.shape[:2])
    return select_primitive(paths, clearance, c, amplitudes, goal)


def timed(fn, repeats: int, clock=time.perf_counter):
    times, result = [], None
    for _ in range(repeats):
        t0 = clock()
        result = fn()
        times.append(clock() - t0)
    return np.array(times), result


def route_replans(m, state, goal, repeats: int):
    """(CPU times cached, CPU times full scan, ms route alone each, same plans, guidance) of the
    default planner's replan (c 0.2 m, route every replan), interleaved."""
    new, old, same, guidance = [], [], True, None
    for _ in range(repeats):
        results = []
        for scan in (False, True):
            planner = HorizonPlanner(HorizonParams(min_clearance_m=0.2, route_every_replans=1), Context())
            with full_scan_route() if scan else contextlib.nullcontext():
                t0 = time.process_time()
                r = planner.plan(state, goal, m)
                (old if scan else new).append(time.process_time() - t0)
            results.append(r)
        same &= same_plan(*results)
        guidance = results[0].info.get("guidance") if isinstance(results[0], Plan) else f"Stop: {results[0].reason}"
    return np.array(new), np.array(old), same, guidance


def route_rows(m, state, hp, route_repeats: int):
    """Route alone (cached, full scan) and horizon + route (cached, full scan), interleaved."""
    goal = state.position_m + np.array([6.0, 0.5, 0.0])

    def route_of(scan: bool):
        return plan_route(m, state.position_m[:2], goal[:2], 0.4, 0.2, hp.route_cell_m, hp.route_margin_m,
                          hp.route_max_cells, hp.unseen_penalty_m, state.position_m[None, :2], hp.body_radius_m,
                          full_scan=scan)

    t_route, t_scan, route, route_same = [], [], None, True
    for _ in range(route_repeats):  # interleaved: the load on the machine hits both alike
        t0 = time.process_time()
        route = route_of(False)
        t_route.append(time.process_time() - t0)
        t0 = time.process_time()
        scanned = route_of(True)
        t_scan.append(time.process_time() - t0)
        route_same &= same_route(route, scanned)
    far_goal = state.position_m + np.array([9.0, 0.5, 0.0])  # past the observed hallway: the route leads
    r_new, r_old, plans_same, r_guidance = route_replans(m, state, far_goal, route_repeats)
    line = (f"    route alone {np.median(t_route) * 1e3:8.1f} ms CPU ({'length %.1f m' % route.length_m if route is not None else 'no route'});"
            f" full scan {np.median(t_scan) * 1e3:8.1f} ms: x{np.median(t_scan) / np.median(t_route):.1f};"
            f" same route: {'yes' if route_same else 'NO'}\n"
            f"    horizon + route (goal 9 m ahead, guided by {r_guidance}, {len(r_new)} replans, CPU):"
            f" {np.median(r_new) * 1e3:.1f} ms median, {np.percentile(r_new, 95) * 1e3:.1f} ms p95;"
            f" full scan {np.median(r_old) * 1e3:.1f} / {np.percentile(r_old, 95) * 1e3:.1f} ms"
            f" (x{np.median(r_old) / np.median(r_new):.2f} / x{np.percentile(r_old, 95) / np.percentile(r_new, 95):.2f});"
            f" same plans: {'yes' if plans_same else 'NO'}")
    figures = (np.median(t_route), np.median(t_scan), np.median(r_new), np.percentile(r_new, 95),
               np.median(r_old), np.percentile(r_old, 95))
    return line, figures, route


def print_route_growth(first, last) -> None:
    """``first``, ``last``: (size, route, scan, new median, new p95, old median, old p95)."""
    print(f"route alone, growth {first[0]} -> {last[0]} voxels: x{last[1] / first[1]:.2f} (full scan x{last[2] / first[2]:.2f})")
    print(f"default planner with its route, growth {first[0]} -> {last[0]} voxels (CPU, goal <= 1.3):"
          f" median x{last[3] / first[3]:.2f}, p95 x{last[4] / first[4]:.2f};"
          f" with the full scan: median x{last[5] / first[5]:.2f}, p95 x{last[6] / first[6]:.2f}")


def route_only(args) -> None:
    rows = []
    for n in args.sizes:
        m, build_s, scene_n = build_map(n)
        state = state_at(1.0, 0.0, 0.4)
        t0 = time.perf_counter()
        m.clearance(state.position_m[None])  # the map's first query, apart
        first_s = time.perf_counter() - t0
        line, figures, _ = route_rows(m, state, HorizonParams(), args.route_repeats)
        print(f"{n:>9d} voxels (built {build_s:5.1f} s, first query {first_s * 1e3:7.1f} ms, {scene_n} in the scene):\n{line}")
        rows.append((n, *figures))
    if len(rows) > 1:
        print_route_growth(rows[0], rows[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[30_000, 100_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=50, help="primitive replans per size")
    parser.add_argument("--rrt-repeats", type=int, default=3)
    parser.add_argument("--route-repeats", type=int, default=20, help="route and horizon + route replans per size (each side)")
    parser.add_argument("--route-only", action="store_true", help="only the route rows (cached vs full scan)")
    args = parser.parse_args()
    if args.route_only:
        route_only(args)
        return

    primitives = MotionPrimitivePlanner(PrimitivesParams(preset="paper-comparison"), Context())
    exact = MotionPrimitivePlanner(PrimitivesParams(preset="paper-comparison", collision_check="exact"), Context())
    lib = primitives.library
    print(f"primitives: {lib.count} x {lib.points_body_m.shape[1]} points, c = {primitives.required_clearance_m} m")
    rows = []
    for n in args.sizes:
        m, build_s, scene_n = build_map(n)
        state = state_at(1.0, 0.0, 0.4)
        goal = state.position_m + np.array([6.0, 0.5, 0.0])
        first_t0 = time.perf_counter()
        primitives.plan(state, goal, m)  # first query fills the map's lazy clearance field here
        first_s = time.perf_counter() - first_t0
        t_prim, plan = timed(lambda: primitives.plan(state, goal, m), args.repeats)
        # Attribute the tail: CPU time excludes preemption by other processes; pausing the
        # garbage collector removes its pauses.
        t_cpu, _ = timed(lambda: primitives.plan(state, goal, m), args.repeats, clock=time.process_time)
        gc.collect()
        gc.disable()
        t_nogc, _ = timed(lambda: primitives.plan(state, goal, m), args.repeats)
        gc.enable()
        t_exact, plan_exact = timed(lambda: exact.plan(state, goal, m), max(3, args.repeats // 10))
        occupied = m.occupied_points()
        paths = primitives.candidates_world_m(state)
        base_repeats = 3 if n <= 100_000 else 1
        t_base, sel = timed(
            lambda: exhaustive_selection(paths, occupied, primitives.required_clearance_m, lib.amplitudes_rad_s, goal),
            base_repeats,
        )
        same = sel.index == plan.chosen_index and np.array_equal(sel.feasible, plan.feasible)
        rrt_times, rrt_checks, connect_times, stops = [], [], [], set()
        for seed in range(args.rrt_repeats):
            rrt = RRTStarPlanner(RRTStarParams(min_clearance_m=0.2), Context(seed=seed))
            t0 = time.perf_counter()
            r = rrt.plan(state, goal, m)
            rrt_times.append(time.perf_counter() - t0)
            rrt_checks.append(r.info.get("state_checks", 0))
            stops.add(r.info.get("stopped_by") or f"Stop: {getattr(r, 'reason', '')}")
            connect = RRTStarPlanner(RRTStarParams(min_clearance_m=0.2, planner="RRTConnect"), Context(seed=seed))
            t0 = time.perf_counter()
            rc = connect.plan(state, goal, m)
            connect_times.append(time.perf_counter() - t0)
            if not isinstance(rc, Plan):
                stops.add(f"RRTConnect Stop: {rc.reason}")
        times, result = [], None
        for _ in range(max(3, args.repeats // 5)):
            planner = HorizonPlanner(HorizonParams(min_clearance_m=0.2, route_every_replans=1), Context())
            t0 = time.perf_counter()
            result = planner.plan(state, goal, m)
            times.append(time.perf_counter() - t0)
        horizon = (np.median(times), result)
        route_line, route_figures, route = route_rows(m, state, HorizonParams(), args.route_repeats)

        def describe(result):
            if isinstance(result, Plan):
                i = result.info
                route_ms = f", route {i['route_time_s'] * 1e3:.1f} ms" if i.get("route_computed") else ", no route computed"
                return f"plan, guided by {i.get('guidance')}{route_ms}"
            return f"Stop: {result.reason}"

        rows.append((n, np.median(t_prim), np.percentile(t_prim, 90), np.median(t_exact), np.median(t_base),
                     np.median(rrt_times), np.median(connect_times), horizon[0], *route_figures))
        print(
            f"{n:>9d} voxels (built {build_s:5.1f} s, first query {first_s * 1e3:7.1f} ms, {len(occupied)} occupied,"
            f" {scene_n} in the scene):\n"
            f"    primitives  {np.median(t_prim) * 1e3:8.3f} ms median, {np.percentile(t_prim, 90) * 1e3:8.3f} ms p90"
            f"   (chose A = {plan.info['amplitude_rad_s']:+.2f} rad/s, {plan.info['feasible_count']} feasible)\n"
            f"    (CPU time)  {np.median(t_cpu) * 1e3:8.3f} ms median, {np.percentile(t_cpu, 90) * 1e3:8.3f} ms p90\n"
            f"    (GC paused) {np.median(t_nogc) * 1e3:8.3f} ms median, {np.percentile(t_nogc, 90) * 1e3:8.3f} ms p90\n"
            f"    exhaustive  {np.median(t_base) * 1e3:8.1f} ms   -> ours is {np.median(t_base) / np.median(t_prim):9.0f}x faster;"
            f" same choice and feasibility: {'yes' if same else 'NO'}\n"
            f"    exact fcl   {np.median(t_exact) * 1e3:8.1f} ms   (chose index {getattr(plan_exact, 'chosen_index', None)})\n"
            f"    RRTstar     {np.median(rrt_times) * 1e3:8.1f} ms   ({int(np.median(rrt_checks))} state checks, stopped by {'/'.join(sorted(stops))})\n"
            f"    RRTConnect  {np.median(connect_times) * 1e3:8.1f} ms\n"
            f"    horizon     {horizon[0] * 1e3:8.1f} ms   ({describe(horizon[1])})\n"
            f"{route_line}"
        )
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        print(f"growth {first[0]} -> {last[0]} voxels: primitives x{last[1] / first[1]:.2f}, exhaustive x{last[4] / first[4]:.1f},"
              f" RRTstar x{last[5] / first[5]:.2f}, RRTConnect x{last[6] / first[6]:.2f}, horizon x{last[7] / first[7]:.2f},"
              f" route x{last[8] / first[8]:.2f} (full scan x{last[9] / first[9]:.2f})")
        print_route_growth((first[0], *first[8:]), (last[0], *last[8:]))
    print("per replan against the paper's single-step selection (primitives): "
          + ", ".join(f"{r[0]}: horizon {r[7] / r[1]:.0f}x, horizon + route {(r[7] + r[8]) / r[1]:.0f}x" for r in rows))
    worst = max(r[1] for r in rows)
    print(f"primitives worst median {worst * 1e3:.3f} ms per replan (target <= 2 ms): {'ok' if worst <= 2e-3 else 'MISSED'}")


if __name__ == "__main__":
    main()
