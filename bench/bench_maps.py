"""Map backend benchmarks: TSDF integration rate and clearance query cost vs map size.

    python bench/bench_maps.py            # all three
    python bench/bench_maps.py --only replan|tsdf|clearance

TSDF: 640x480 exact depth of a synthetic hallway (KINECT intrinsics), the camera advancing
0.1 m per frame; ``integrate`` alone (the clearance field is refreshed lazily by queries), the
first query after all frames, the whole field, and integrate followed by a query every frame
(without and with ``carve_contradicted``).
Replan: the first clearance query after K new frames (the planner's cost per replan), lazy
field against the eager recompute it replaced (see ``bench_replan``).
Clearance: 11 primitives x 16 points (arcs of 1.5 m at 0.4 m height) against maps of 1e4, 1e5
and 1e6 occupied voxels (synthetic TSDF-like hallway walls), compared with the original's
all-pairs numpy distance from every query point to every occupied voxel, in this process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mononav_core.camera import KINECT
from mononav_core.testing.maps import box_room_depth, camera_pose
from mononav_core.types import DepthImage
from mononav_maps.occupancy import OccupancyMap
from mononav_maps.synthetic import hallway_length_m, hallway_points
from mononav_maps.tsdf import TSDFMap

VOXEL = 3.0 / 64.0


def bench_tsdf(frames: int = 40) -> None:
    lo, hi = np.array([-1.0, -1.25, 0.0]), np.array([25.0, 1.25, 2.6])
    poses = [camera_pose(0.1 * i, 0.2 * np.sin(0.2 * i), 0.5, 0.1 * np.sin(0.1 * i)) for i in range(frames)]
    depths = [DepthImage(box_room_depth(KINECT, T, lo, hi), KINECT) for T in poses]
    color = np.full(KINECT.shape + (3,), 128, np.uint8)
    m = TSDFMap(TSDFMap.Params())
    m.integrate(depths[0], poses[0], color)  # warm up Open3D
    t0 = time.perf_counter()
    for d, T in zip(depths[1:], poses[1:]):
        m.integrate(d, T, color)
    integrate_s = (time.perf_counter() - t0) / (frames - 1)
    t0 = time.perf_counter()
    m.clearance(np.array([[poses[-1][0, 3] + 1.0, 0.0, 0.5]]))
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    m._field.refresh_all()
    whole_s = time.perf_counter() - t0
    m2 = TSDFMap(TSDFMap.Params())
    m2.integrate(depths[0], poses[0], color)
    m2.clearance(np.zeros((1, 3)))
    q = np.array([[0.5, 0.0, 0.5]])
    t0 = time.perf_counter()
    for d, T in zip(depths[1:], poses[1:]):
        m2.integrate(d, T, color)
        m2.clearance(q + T[:3, 3] * [1, 1, 0])
    both_s = (time.perf_counter() - t0) / (frames - 1)
    # The same with carving (the default config's): the contradiction check runs every frame.
    m3 = TSDFMap(TSDFMap.Params(carve_contradicted=True))
    m3.integrate(depths[0], poses[0], color)
    m3.clearance(np.zeros((1, 3)))
    t0 = time.perf_counter()
    for d, T in zip(depths[1:], poses[1:]):
        m3.integrate(d, T, color)
        m3.clearance(q + T[:3, 3] * [1, 1, 0])
    carve_s = (time.perf_counter() - t0) / (frames - 1)
    s = m.stats()
    print(f"TSDF 640x480, {frames - 1} frames, CPU:0, preallocated {s['preallocated_bytes'] / 2**20:.0f} MiB, "
          f"{s['active_blocks']} blocks, {s['occupied_cells']} occupied voxels")
    print(f"  integrate only:               {1e3 * integrate_s:7.1f} ms/frame = {1 / integrate_s:6.1f} Hz (target >= 20 Hz)")
    print(f"  first query after all:        {1e3 * first_s:7.1f} ms (lazy: the blocks it reads)")
    print(f"  whole field after all:        {1e3 * whole_s:7.1f} ms (refresh_all: what stats() pays)")
    print(f"  integrate + query each frame: {1e3 * both_s:7.1f} ms/frame = {1 / both_s:6.1f} Hz")
    print(f"  the same, carve_contradicted: {1e3 * carve_s:7.1f} ms/frame = {1 / carve_s:6.1f} Hz "
          f"(x{carve_s / both_s:.2f}; {m3.stats()['carved_votes']} votes: exact depth contradicts little)")


def primitives(origin_xy, rng, z_m: float = 0.4, yaw_rad: float = 0.0, extension_m: float = 0.0,
               extension_points: int = 10) -> np.ndarray:
    """11 arcs x 16 points, 1.5 m long, yaw rates spread over +-1 rad/m, from ``origin_xy`` at
    height ``z_m`` heading ``yaw_rad``; optionally each continued straight for ``extension_m``."""
    s = np.linspace(0.0, 1.5, 16)
    out = []
    for k in np.linspace(-1.0, 1.0, 11):
        heading = yaw_rad + k * s + rng.uniform(-0.1, 0.1)
        ds = np.diff(s, prepend=0.0)
        x = origin_xy[0] + np.cumsum(ds * np.cos(heading))
        y = origin_xy[1] + np.cumsum(ds * np.sin(heading))
        if extension_m > 0:
            e = extension_m * np.arange(1, extension_points + 1) / extension_points
            x = np.concatenate([x, x[-1] + e * np.cos(heading[-1])])
            y = np.concatenate([y, y[-1] + e * np.sin(heading[-1])])
        out.append(np.stack([x, y, np.full_like(x, z_m)], axis=1))
    return np.concatenate(out)


def all_pairs(points: np.ndarray, occupied: np.ndarray, chunk: int = 20000) -> np.ndarray:
    """The original's check: distance from every point to every occupied voxel (numpy)."""
    best = np.full(len(points), np.inf)
    for i in range(0, len(occupied), chunk):
        d = np.linalg.norm(points[:, None, :] - occupied[None, i:i + chunk, :], axis=2).min(axis=1)
        best = np.minimum(best, d)
    return best


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench_clearance(sizes=(10_000, 100_000, 1_000_000)) -> None:
    rng = np.random.default_rng(0)
    results = {}
    print("Clearance of 11 primitives x 16 points (median of repeats; map built once per size)")
    for n in sizes:
        pts = hallway_points(n, VOXEL)
        t0 = time.perf_counter()
        m = OccupancyMap.from_occupied_points(pts, OccupancyMap.Params(voxel_size_m=VOXEL))
        m._field.refresh_all()  # the whole field, so that the timed queries are clean lookups
        build_s = time.perf_counter() - t0
        occ = m.occupied_points()
        length = hallway_length_m(n, VOXEL)
        queries = [primitives((rng.uniform(0.2, max(0.3, length - 1.7)), 0.0), rng) for _ in range(50)]
        it = iter(queries * 40)
        ours = timed(lambda: m.clearance(next(it)), 500)
        qb = queries[0]
        base = timed(lambda: all_pairs(qb, occ), 5 if n <= 100_000 else 2)
        mine, ref = m.clearance(qb), np.minimum(all_pairs(qb, occ), m.max_clearance_m)
        err = float(np.max(np.abs(mine - ref)))
        results[n] = (ours, base)
        print(f"  {len(occ):>8d} voxels: ours {1e6 * ours:8.1f} us, all-pairs {1e3 * base:9.1f} ms, "
              f"speed-up {base / ours:9.0f}x, max |diff| {err:.4f} m, build {build_s:5.1f} s, "
              f"{m.stats()['bytes'] / 2**20:.0f} MiB")
    if 100_000 in results:
        print(f"  speed-up at 1e5: {results[100_000][1] / results[100_000][0]:.0f}x (target >= 100x)")
    if 10_000 in results and 1_000_000 in results:
        print(f"  ours 1e6 / 1e4: {results[1_000_000][0] / results[10_000][0]:.2f} (target <= 2)")


def old_eager_refresh(field) -> int:
    """The field's update before it was lazy (commit 236348d), as the baseline: every stale block
    at once, scipy's EDT over tiles of 12^3 blocks plus a margin of the cap."""
    from scipy import ndimage

    from mononav_maps.blockstore import unpack

    stale = field.stale_blocks()
    if not len(stale):
        return 0
    affected = unpack(stale)
    B, R, T = field.block_size, field.radius_cells, 12
    tiles = np.floor_divide(affected, T)
    order = np.lexsort((tiles[:, 2], tiles[:, 1], tiles[:, 0]))
    affected, tiles = affected[order], tiles[order]
    starts = np.flatnonzero(np.any(np.diff(tiles, axis=0) != 0, axis=1)) + 1
    cap = np.float32(field.field_cap_m)  # the field stores one cell past the reported cap (clearance.py)
    for group in np.split(affected, starts):
        b_lo, b_hi = group.min(axis=0), group.max(axis=0)
        lo = b_lo * B - R
        obstacles = field._obstacle_region(lo, (b_hi - b_lo + 1) * B + 2 * R)
        distance = None
        if obstacles.any():
            distance = np.minimum(ndimage.distance_transform_edt(~obstacles, sampling=field.voxel_size_m), cap).astype(np.float32)
        keep, drop = [], []
        for b in group:
            o = (b - b_lo) * B + R
            block = None if distance is None else distance[o[0]:o[0] + B, o[1]:o[1] + B, o[2]:o[2] + B]
            (drop.append(b) if block is None or block.min() >= cap else keep.append((b, block)))
        if drop:
            field.store.remove_blocks(np.array(drop))
        if keep:
            slots = field.store.ensure_blocks(np.array([b for b, _ in keep]))
            for slot, (_, block) in zip(slots.tolist(), keep):
                field.store.pool["distance"][slot] = block
    field._stale = np.zeros(0, dtype=np.int64)
    return len(affected)


def bench_replan(ks=(1, 4), trials: int = 5, noise: float = 0.03) -> dict:
    """First clearance query after K new frames, as between two replans of a flight.

    A camera at 0.5 m flies down a 2.5 m wide hallway at 0.125 m per frame (0.5 m/s at 4 Hz),
    with 3% per-pixel multiplicative depth noise (so surfaces keep changing a little, as with
    estimated depth). Before each trial the maps have fused 12 frames with a replan every 4.
    Then K frames arrive and the planner asks 11 primitives x 16 points + 1 m extensions
    (11 x 26 points) at the vehicle's pose. Three maps get the same frames: ``old eager``
    recomputes every stale block with the previous code's scipy tiles, ``eager`` recomputes
    every stale block with the current transform, ``lazy`` (what the maps do) only the blocks
    the query reads.
    """
    lo, hi = np.array([-1.0, -1.25, 0.0]), np.array([40.0, 1.25, 2.6])
    rng = np.random.default_rng(1)
    n = 12 + trials * (max(ks) + 4) * len(ks) + 8
    poses = [camera_pose(0.125 * i, 0.3 * np.sin(0.15 * i), 0.5, 0.15 * np.sin(0.1 * i)) for i in range(n)]
    color = np.full(KINECT.shape + (3,), 128, np.uint8)

    def frame(i):
        d = box_room_depth(KINECT, poses[i], lo, hi)
        if noise:
            d = d * (1.0 + noise * rng.standard_normal(d.shape)).astype(np.float32)
        return DepthImage(d, KINECT)

    modes = ("old eager", "eager", "lazy")
    maps = {mode: TSDFMap(TSDFMap.Params()) for mode in modes}

    def query(i):
        T = poses[i]
        yaw = float(np.arctan2(T[1, 2], T[0, 2]))  # the optical axis (camera z) in the world
        return primitives(T[:2, 3], np.random.default_rng(i), z_m=0.5, yaw_rad=yaw, extension_m=1.0)

    def integrate(i):
        f = frame(i)
        for m in maps.values():
            m.integrate(f, poses[i], color)

    def plan(i):
        out = {}
        for mode, m in maps.items():
            q = query(i)
            t0 = time.perf_counter()
            if mode != "lazy":
                m._sync()
                (old_eager_refresh if mode == "old eager" else lambda f: f.refresh_all())(m._field)
            d = m.clearance(q)
            out[mode] = (time.perf_counter() - t0, d)
        return out

    i = 0
    for _ in range(12):
        integrate(i)
        if i % 4 == 3:
            plan(i)
        i += 1
    results = {}
    print(f"Replan after frames: TSDF, 640x480 hallway frames ({noise:.0%} depth noise), first query of "
          f"11 x 26 points (primitives + 1 m extensions); median of {trials} trials")
    for k in ks:
        times = {mode: [] for mode in modes}
        computed = []
        for _ in range(trials):
            for _ in range(k):
                integrate(i)
                i += 1
            before = maps["lazy"]._field.blocks_computed
            out = plan(i - 1)
            computed.append(maps["lazy"]._field.blocks_computed - before)
            ref = out["old eager"][1]
            for mode in modes:
                assert np.allclose(out[mode][1], ref, atol=1e-6), f"{mode} differs from old eager"
                times[mode].append(out[mode][0])
            for _ in range(4 - k if k < 4 else 0):  # keep the vehicle moving between trials
                integrate(i)
                i += 1
            plan(i - 1)
        med = {mode: float(np.median(v)) for mode, v in times.items()}
        results[k] = med
        print(f"  K={k}: old eager {1e3 * med['old eager']:7.1f} ms, eager {1e3 * med['eager']:7.1f} ms, "
              f"lazy {1e3 * med['lazy']:6.1f} ms (max {1e3 * max(times['lazy']):.1f}; "
              f"{int(np.median(computed))} blocks of 8^3 computed), "
              f"lazy speed-up {med['old eager'] / med['lazy']:.0f}x vs old eager")
    if 4 in results:
        print(f"  K=4 lazy: {1e3 * results[4]['lazy']:.1f} ms (target < 50 ms); results equal in all modes")
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["tsdf", "clearance", "replan"])
    args = ap.parse_args()
    if args.only in (None, "replan"):
        bench_replan()
    if args.only in (None, "tsdf"):
        bench_tsdf()
    if args.only in (None, "clearance"):
        bench_clearance()


if __name__ == "__main__":
    main()
