"""Map backend benchmarks: TSDF integration rate and clearance query cost vs map size.

    python bench/bench_maps.py            # both
    python bench/bench_maps.py --only tsdf|clearance

TSDF: 640x480 exact depth of a synthetic hallway (KINECT intrinsics), the camera advancing
0.1 m per frame; ``integrate`` alone (the clearance field is updated lazily at the next query)
and integrate followed by a query every frame.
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
    m.clearance(np.zeros((1, 3)))
    catch_up_s = time.perf_counter() - t0
    m2 = TSDFMap(TSDFMap.Params())
    m2.integrate(depths[0], poses[0], color)
    m2.clearance(np.zeros((1, 3)))
    q = np.array([[0.5, 0.0, 0.5]])
    t0 = time.perf_counter()
    for d, T in zip(depths[1:], poses[1:]):
        m2.integrate(d, T, color)
        m2.clearance(q + T[:3, 3] * [1, 1, 0])
    both_s = (time.perf_counter() - t0) / (frames - 1)
    s = m.stats()
    print(f"TSDF 640x480, {frames - 1} frames, CPU:0, preallocated {s['preallocated_bytes'] / 2**20:.0f} MiB, "
          f"{s['active_blocks']} blocks, {s['occupied_cells']} occupied voxels")
    print(f"  integrate only:               {1e3 * integrate_s:7.1f} ms/frame = {1 / integrate_s:6.1f} Hz (target >= 20 Hz)")
    print(f"  clearance catch-up after all: {1e3 * catch_up_s:7.1f} ms once")
    print(f"  integrate + query each frame: {1e3 * both_s:7.1f} ms/frame = {1 / both_s:6.1f} Hz")


def primitives(origin_xy, rng) -> np.ndarray:
    """11 arcs x 16 points, 1.5 m long, yaw rates spread over +-1 rad/m, from a point at 0.4 m."""
    s = np.linspace(0.0, 1.5, 16)
    out = []
    for k in np.linspace(-1.0, 1.0, 11):
        heading = k * s + rng.uniform(-0.1, 0.1)
        ds = np.diff(s, prepend=0.0)
        x = origin_xy[0] + np.cumsum(ds * np.cos(heading))
        y = origin_xy[1] + np.cumsum(ds * np.sin(heading))
        out.append(np.stack([x, y, np.full_like(x, 0.4)], axis=1))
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
        m.clearance(np.zeros((1, 3)))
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["tsdf", "clearance"])
    args = ap.parse_args()
    if args.only in (None, "tsdf"):
        bench_tsdf()
    if args.only in (None, "clearance"):
        bench_clearance()


if __name__ == "__main__":
    main()
