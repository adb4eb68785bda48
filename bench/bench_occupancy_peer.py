"""The ``occupancy`` backend side by side with OctoMap (pyoctomap, the maps plugin's ``peer`` extra).

    python bench/bench_occupancy_peer.py                 # everything (~10-15 min on a loaded 2-core machine)
    python bench/bench_occupancy_peer.py --only rays     # rays|replan|every|long|noise
    python bench/bench_occupancy_peer.py --quick         # fewer frames

Setup (issue 19): one process, frames alternating between the backends, both given exactly the
same rays (the valid pixels of every ``ray_stride_px``-th pixel in x and y, end points at the
measured depth, range <= 7 m; OctoMap's ``insertPointCloud`` from the camera centre,
``discretize`` off unless said), voxel 0.05 m, p_hit 0.7, p_miss 0.4, clamping 0.12/0.97,
occupied above 0.5. Depth: exact z-depth of the simulator's ``straight-hallway`` world
(2.5 m wide, 2.6 m high, 16 m long; the long run 40 m with seeded boxes and columns) rendered
for the Kinect camera (640x480, fx 525) and its half (320x240), the camera flying down the
hallway at 1 m height, 0.1 m per frame, weaving +-0.3 m and +-0.15 rad. ``ours`` is the
backend as configured by default (coarse carving on); ``exact`` is ``coarse_carving: false``;
``reference`` is the integration before issue 19 (tests/test_maps_occupancy_reference.py).
Replan: one frame then the clearance of 11 primitives x 26 points ahead of the camera (ours:
the lazy field; OctoMap: DynamicEDT3D over the hallway's box, updated after each frame).
Memory: ours the block pools as allocated (``BlockStore.nbytes``), OctoMap ``memoryUsage()``;
per mapped cell, over the cells each map knows (OctoMap's leaves counted as the voxels they
cover). Our peak is the largest numpy allocation high-water mark during one ``integrate``
(tracemalloc). Figures are medians over frames; the machine is shared, so compare ratios.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins" / "maps" / "tests"))

from mononav_core.camera import KINECT, KINECT_HALF  # noqa: E402
from mononav_core.frames import T_BODY_CAMERA_FORWARD  # noqa: E402
from mononav_core.geometry import pose_2d  # noqa: E402
from mononav_core.interfaces import Context  # noqa: E402
from mononav_core.types import DepthImage, View  # noqa: E402
from mononav_maps.blockstore import pack  # noqa: E402
from mononav_maps.inputs import check_frame  # noqa: E402
from mononav_maps.occupancy import OccupancyMap  # noqa: E402
from test_maps_occupancy_reference import ReferenceOccupancy, agreement  # noqa: E402

VOXEL = 0.05
GRID_SHIFT = VOXEL / 2
EYE_Z = 1.0
PARAMS = dict(voxel_size_m=VOXEL, hit_probability=0.7, miss_probability=0.4, clamp_min_probability=0.12,
              clamp_max_probability=0.97, occupied_probability=0.5, depth_max_m=7.0, max_blocks=400_000)


def import_octomap():
    try:
        import pyoctomap
    except ImportError as e:  # the backend never needs it; the bench does
        sys.exit(f"bench_occupancy_peer: pyoctomap is not installed ({e}); pip install -e 'plugins/maps[peer]'")
    return pyoctomap


def new_octree(pyoctomap):
    t = pyoctomap.OcTree(VOXEL)
    t.setProbHit(0.7)
    t.setProbMiss(0.4)
    t.setClampingThresMin(0.12)
    t.setClampingThresMax(0.97)
    t.setOccupancyThres(0.5)
    return t


# -- scenes -------------------------------------------------------------------------------------
class Scene:
    """Exact depth of a simulator world along a weaving flight down its hallway."""

    def __init__(self, length_m: float, obstacles: int = 0, seed: int = 0):
        from mononav_vehicles.sim.params import WorldParams
        from mononav_vehicles.sim.render import Renderer
        from mononav_vehicles.sim.scene import WorldScene
        from mononav_vehicles.sim.worlds import build_world

        p = WorldParams(family="straight-hallway", length_m=length_m, random_obstacles=obstacles,
                        obstacle_passage_m=1.0)
        self.world = build_world(p, seed)
        self.renderer = Renderer(WorldScene(self.world), seed=seed)
        self.length_m = length_m

    def pose(self, i: int) -> np.ndarray:
        return pose_2d(0.1 * i, 0.3 * np.sin(0.15 * i), EYE_Z, 0.15 * np.sin(0.1 * i)) @ T_BODY_CAMERA_FORWARD

    def frame(self, i: int, camera) -> tuple[DepthImage, np.ndarray]:
        T = self.pose(i)
        return DepthImage(self.renderer.depth(camera, T), camera), T


def octomap_points(depth: DepthImage, T: np.ndarray, stride: int):
    """The end points of exactly the rays the occupancy map casts (its pixels, its ranges), and the origin."""
    frame = check_frame(depth, T, None, PARAMS["depth_max_m"])
    off = stride // 2
    d = frame.depth_m[off::stride, off::stride]
    valid = d > 0
    rc = frame.camera.ray_directions()[off::stride, off::stride][valid]
    r = d[valid].astype(np.float64) / rc[:, 2]
    ends = T[:3, 3] + (rc @ T[:3, :3].T) * r[:, None]
    # Shifted by half a voxel: OctoMap's cell [k, k + 1) * v is then our cell k (centre k * v),
    # so both maps voxelise the scene on the same grid and their cells compare one to one.
    return np.ascontiguousarray(ends + GRID_SHIFT, dtype=np.float64), np.ascontiguousarray(T[:3, 3] + GRID_SHIFT, dtype=np.float64)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def med_ms(xs) -> float:
    return 1e3 * float(np.median(xs)) if len(xs) else float("nan")


def goal(label: str, ok: bool, detail: str) -> None:
    print(f"  GOAL {label}: {'met' if ok else 'NOT met'} ({detail})")


# -- octomap cell states --------------------------------------------------------------------------
def octomap_cells(tree, band=None):
    """(keys (N, 3) int64 of unit cells, occupied (N,)) of every leaf, expanded to voxels."""
    res = tree.getResolution()
    keys, occ = [], []
    for it in tree.begin_leafs():
        n = max(1, int(round(it.getSize() / res)))
        c = np.asarray(it.getCoordinate(), dtype=np.float64)
        lo = np.floor((c - 0.5 * n * res) / res + 0.5).astype(np.int64)  # corner key minus 32768 = our cell (GRID_SHIFT)
        if n == 1:
            keys.append(lo[None])
        else:
            r = np.arange(n)
            keys.append(np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3) + lo)
        occ.append(np.full(len(keys[-1]), bool(tree.isNodeOccupied(it))))
    if not keys:
        return np.zeros((0, 3), np.int64), np.zeros(0, bool)
    k, o = np.concatenate(keys), np.concatenate(occ)
    if band is not None:
        z = k[:, 2] * res  # our cell centres (GRID_SHIFT)
        keep = (z >= band[0]) & (z <= band[1])
        k, o = k[keep], o[keep]
    return k, o


def mapped_cells(tree) -> int:
    res = tree.getResolution()
    return int(sum(max(1, int(round(it.getSize() / res))) ** 3 for it in tree.begin_leafs()))


def our_memory(m: OccupancyMap) -> dict:
    s = m._store
    used = len(s) * s.block_bytes
    known = int(m.stats()["known_cells"])
    return {"allocated": s.nbytes, "used": used, "known": known}


# -- sections -------------------------------------------------------------------------------------
def bench_rays(pyoctomap, frames: int, stride: int, camera, label: str, reference_frames: int) -> dict:
    scene = Scene(16.0)
    ours, exact = OccupancyMap(OccupancyMap.Params(ray_stride_px=stride, **PARAMS)), \
        OccupancyMap(OccupancyMap.Params(ray_stride_px=stride, coarse_carving=False, **PARAMS))
    ref = ReferenceOccupancy(OccupancyMap.Params(ray_stride_px=stride, **PARAMS))
    tree, tree_d = new_octree(pyoctomap), new_octree(pyoctomap)
    t_ours, t_exact, t_oct, t_oct_d, t_ref, n_rays = [], [], [], [], [], []
    for i in range(frames):
        depth, T = scene.frame(i, camera)
        pts, origin = octomap_points(depth, T, stride)
        n_rays.append(len(pts))
        t_ours.append(timed(lambda: ours.integrate(depth, T))[0])
        t_oct.append(timed(lambda: tree.insertPointCloud(pts, origin, -1.0, False, False))[0])
        t_exact.append(timed(lambda: exact.integrate(depth, T))[0])
        if stride == 1:
            t_oct_d.append(timed(lambda: tree_d.insertPointCloud(pts, origin, -1.0, False, True))[0])
        if i < reference_frames:
            t_ref.append(timed(lambda: ref.integrate(depth, T))[0])
    print(f"{label}: {frames} frames, {int(np.median(n_rays))} rays/frame (stride {stride})")
    print(f"  ours (coarse carving) {med_ms(t_ours):8.1f} ms/frame | exact rule {med_ms(t_exact):8.1f} | "
          f"OctoMap {med_ms(t_oct):8.1f}" + (f" | OctoMap discretize {med_ms(t_oct_d):8.1f}" if t_oct_d else "")
          + (f" | before issue 19 {med_ms(t_ref):8.1f} ({len(t_ref)} frames)" if t_ref else ""))
    r = med_ms(t_oct) / med_ms(t_ours)
    print(f"  OctoMap / ours = {r:.2f}x; OctoMap / exact = {med_ms(t_oct) / med_ms(t_exact):.2f}x"
          + (f"; before / ours = {med_ms(t_ref) / med_ms(t_ours):.1f}x" if t_ref else ""))
    out = {"ratio": r, "ours_ms": med_ms(t_ours), "oct_ms": med_ms(t_oct), "oct_d_ms": med_ms(t_oct_d)}
    if reference_frames:
        # Agreement on the frames the reference integrated: rebuild ours on those frames only.
        m2 = OccupancyMap(OccupancyMap.Params(ray_stride_px=stride, **PARAMS))
        for i in range(reference_frames):
            m2.integrate(*scene.frame(i, camera))
        a = agreement(*m2.known_cell_states(), *ref.cell_states())
        print(f"  agreement with the map before issue 19 after {reference_frames} frames: {100 * a['agree']:.3f} % of "
              f"{a['cells']} cells ({a['only_b_known']} known only to it, {a['a_occ_b_free']} occupied in ours but free in it, "
              f"{a['only_a_known']} known only to ours, {a['a_free_b_occ']} free in ours but occupied in it)")
        out["agree"] = a["agree"]
    if stride == 1:
        depth, T = scene.frame(frames, camera)
        gc.collect()
        tracemalloc.start()
        ours.integrate(depth, T)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out["peak_mb"] = peak / 1e6
        print(f"  peak numpy memory of one integrate: {peak / 1e6:.0f} MB (before issue 19: ~2600 MB)")
    return out


def bench_replan(pyoctomap, frames: int) -> dict:
    from bench_maps import primitives

    scene = Scene(16.0)
    ours = OccupancyMap(OccupancyMap.Params(ray_stride_px=8, **PARAMS))
    tree = new_octree(pyoctomap)
    lo, hi = np.array([-1.6, -1.3, 0.0]) + GRID_SHIFT, np.array([16.1, 1.3, 2.6]) + GRID_SHIFT
    tree.dynamicEDT_generate(1.0, lo, hi, False)
    rng = np.random.default_rng(0)
    t_ours, t_oct = [], []
    for i in range(frames):
        depth, T = scene.frame(i, KINECT)
        pts, origin = octomap_points(depth, T, 8)
        q = primitives((T[0, 3], T[1, 3]), rng, z_m=EYE_Z, extension_m=1.0)

        def ours_replan():
            ours.integrate(depth, T)
            return ours.clearance(q)

        def oct_replan():
            tree.insertPointCloud(pts, origin, -1.0, False, False)
            tree.dynamicEDT_update(True)
            return np.array([tree.dynamicEDT_getDistance(p) for p in q + GRID_SHIFT])

        t_ours.append(timed(ours_replan)[0])
        t_oct.append(timed(oct_replan)[0])
    r = med_ms(t_oct) / med_ms(t_ours)
    print(f"Replan (640x480 frame at stride 8 + clearance of {len(q)} points), {frames} frames")
    print(f"  ours {med_ms(t_ours):8.1f} ms | OctoMap + DynamicEDT3D {med_ms(t_oct):8.1f} ms | OctoMap / ours = {r:.2f}x")
    return {"ratio": r}


def bench_long(pyoctomap, frames: int) -> dict:
    scene = Scene(40.0, obstacles=6, seed=3)
    ours = OccupancyMap(OccupancyMap.Params(ray_stride_px=8, **PARAMS))
    tree = new_octree(pyoctomap)
    checkpoints = sorted({min(100, frames), frames})
    t_ours, t_oct, out = [], [], {}
    for i in range(frames):
        depth, T = scene.frame(i, KINECT)
        pts, origin = octomap_points(depth, T, 8)
        t_ours.append(timed(lambda: ours.integrate(depth, T))[0])
        t_oct.append(timed(lambda: tree.insertPointCloud(pts, origin, -1.0, False, False))[0])
        if i + 1 in checkpoints:
            n = i + 1
            mem = our_memory(ours)
            oct_bytes, oct_cells = int(tree.memoryUsage()), mapped_cells(tree)
            window = slice(max(0, n - 100), n)
            ro = med_ms(t_oct[window]) / med_ms(t_ours[window])
            per_ours, per_used, per_oct = mem["allocated"] / mem["known"], mem["used"] / mem["known"], oct_bytes / oct_cells
            print(f"Long world (40 m hallway, 6 obstacles), after {n} frames (640x480, stride 8):")
            print(f"  integrate, frames {window.start + 1}-{n}: ours {med_ms(t_ours[window]):7.1f} ms | OctoMap "
                  f"{med_ms(t_oct[window]):7.1f} ms | OctoMap / ours = {ro:.2f}x")
            print(f"  memory: ours {mem['allocated'] / 2**20:6.1f} MiB allocated ({mem['used'] / 2**20:.1f} MiB in used blocks) "
                  f"for {mem['known']} known cells = {per_ours:.2f} B/cell ({per_used:.2f} in used blocks); "
                  f"OctoMap {oct_bytes / 2**20:6.1f} MiB for {oct_cells} mapped cells = {per_oct:.2f} B/cell; "
                  f"ours / OctoMap = {per_ours / per_oct:.2f}")
            out[n] = {"ratio": ro, "mem_ratio": per_ours / per_oct}
    return out


def noisy_depth_fn(seed: int = 0):
    """The oracle's ``zoedepth`` profile, as the pipeline applies it (seeded per frame)."""
    from mononav_depth.oracle import OracleDepth

    oracle = OracleDepth(OracleDepth.Params(noise="zoedepth"), Context(seed=seed))
    image = np.zeros(KINECT.shape + (3,), np.uint8)

    def noisy(depth: DepthImage, T, i: int) -> DepthImage:
        view = View(image, KINECT, T, 0.25 * i, frame_index=i, ground_truth_depth_m=depth.depth_m)
        return oracle.estimate(view)

    return noisy


def bench_noise(pyoctomap, frames: int) -> None:
    scene = Scene(16.0)
    noisy = noisy_depth_fn()
    band = (PARAMS.get("obstacle_min_z_m", 0.10), PARAMS.get("obstacle_max_z_m", 2.20))
    maps = {k: OccupancyMap(OccupancyMap.Params(ray_stride_px=8, **PARAMS)) for k in ("exact", "noisy")}
    trees = {k: new_octree(pyoctomap) for k in ("exact", "noisy")}
    for i in range(frames):
        depth, T = scene.frame(i, KINECT)
        for kind, d in (("exact", depth), ("noisy", noisy(depth, T, i))):
            maps[kind].integrate(d, T)
            trees[kind].insertPointCloud(*octomap_points(d, T, 8), -1.0, False, False)
    print(f"Noisy depth (oracle zoedepth profile) vs exact depth, 16 m hallway, {frames} frames, 640x480 stride 8,"
          f" cells in the obstacle band {band[0]}-{band[1]} m:")

    def compare(name, exact_cells, exact_occ, noisy_cells, noisy_occ):
        union = np.union1d(pack(exact_cells), pack(noisy_cells))
        se, sn = np.zeros(len(union), np.int8), np.zeros(len(union), np.int8)  # 0 unknown, 1 free, 2 occupied
        se[np.searchsorted(union, pack(exact_cells))] = np.where(exact_occ, 2, 1)
        sn[np.searchsorted(union, pack(noisy_cells))] = np.where(noisy_occ, 2, 1)
        occ_exact = int(np.sum(se == 2))
        phantom = int(np.sum((sn == 2) & (se != 2)))
        cleared = int(np.sum((se == 2) & (sn == 1)))
        print(f"  {name:8s}: exact map {occ_exact:6d} occupied; noisy map {int(np.sum(sn == 2)):6d} occupied, "
              f"{phantom:6d} phantom (occupied where the exact map is free or unknown; {phantom / max(occ_exact, 1):.2f} per "
              f"real surface cell), {cleared:5d} real surface cells cleared ({100 * cleared / max(occ_exact, 1):.1f} %), "
              f"{occ_exact - cleared} kept; state agreement {100 * np.mean(se == sn):.1f} %")
        return phantom, cleared, occ_exact

    def ours_band(m):
        c, o = m.known_cell_states()
        z = c[:, 2] * VOXEL
        keep = (z >= band[0]) & (z <= band[1])
        return c[keep], o[keep]

    ours_exact, oct_exact = ours_band(maps["exact"]), octomap_cells(trees["exact"], band)
    ours = compare("ours", *ours_exact, *ours_band(maps["noisy"]))
    theirs = compare("OctoMap", *oct_exact, *octomap_cells(trees["noisy"], band))
    print(f"  phantom cells ours / OctoMap = {ours[0] / max(theirs[0], 1):.2f}; per real surface cell "
          f"{(ours[0] / ours[2]) / max(theirs[0] / theirs[2], 1e-9):.2f}; real surface cells kept ours / OctoMap = "
          f"{(ours[2] - ours[1]) / max(theirs[2] - theirs[1], 1):.2f}")
    o_keys = pack(oct_exact[0])
    order = np.argsort(o_keys)
    a = agreement(*ours_exact, o_keys[order], oct_exact[1][order])
    print(f"  exact depth, ours vs OctoMap on the same grid: {100 * a['agree']:.1f} % of {a['cells']} cells agree; "
          f"{a['a_occ_b_free']} occupied in ours and free in OctoMap, {a['a_free_b_occ']} the other way; "
          f"{a['only_b_known']} known only to OctoMap (its exact traversal reaches cells a ray only clips), "
          f"{a['only_a_known']} only to ours")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["rays", "replan", "every", "long", "noise"])
    ap.add_argument("--quick", action="store_true", help="fewer frames (a smoke run)")
    ap.add_argument("--long-frames", type=int, default=300)
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    pyoctomap = import_octomap()
    libs = pyoctomap.get_package_info().get("lib_files", []) if hasattr(pyoctomap, "get_package_info") else []
    octomap_version = next((f.split(".so.")[1] for f in sorted(libs) if f.startswith("liboctomap.so.") and f.count(".") == 4), "?")
    print(f"pyoctomap {getattr(pyoctomap, '__version__', '?')} (OctoMap {octomap_version}), numpy {np.__version__}")
    q = args.quick
    results = {}
    t_start = time.perf_counter()
    if args.only in (None, "rays"):
        results["640"] = bench_rays(pyoctomap, 10 if q else 40, 8, KINECT, "Ray for ray, 640x480", 3 if q else 10)
        results["320"] = bench_rays(pyoctomap, 10 if q else 40, 8, KINECT_HALF, "Ray for ray, 320x240", 3 if q else 10)
    if args.only in (None, "replan"):
        results["replan"] = bench_replan(pyoctomap, 10 if q else 40)
    if args.only in (None, "every"):
        results["every"] = bench_rays(pyoctomap, 3 if q else 8, 1, KINECT, "Every valid pixel, 640x480", 1 if q else 2)
        results["every320"] = bench_rays(pyoctomap, 3 if q else 8, 1, KINECT_HALF, "Every valid pixel, 320x240", 1 if q else 2)
    if args.only in (None, "long"):
        results["long"] = bench_long(pyoctomap, 120 if q else args.long_frames)
    if args.only in (None, "noise"):
        bench_noise(pyoctomap, 10 if q else 40)
    print("Goals (issue 19):")
    if "640" in results:
        r = results["640"]
        goal("ray for ray >= 1.5x faster than OctoMap at 640x480", r["ratio"] >= 1.5, f"{r['ratio']:.2f}x")
        if "agree" in r:
            goal("agreement with the current backend on exact depth >= 99.5 %", r["agree"] >= 0.995, f"{100 * r['agree']:.3f} %")
    if "every" in results:
        r = results["every"]
        goal("every pixel faster than OctoMap's discretize", r["ours_ms"] < r["oct_d_ms"],
             f"ours {r['ours_ms']:.0f} ms vs {r['oct_d_ms']:.0f} ms = {r['oct_d_ms'] / r['ours_ms']:.2f}x")
        goal("every pixel under 500 MB peak", r["peak_mb"] < 500, f"{r['peak_mb']:.0f} MB")
        if "agree" in r:
            goal("every-pixel agreement with the current backend >= 99.5 %", r["agree"] >= 0.995, f"{100 * r['agree']:.3f} %")
    if "replan" in results:
        r = results["replan"]["ratio"]
        goal("a whole replan faster than OctoMap + DynamicEDT3D", r > 1.0, f"{r:.2f}x")
    if "long" in results:
        for n, r in results["long"].items():
            goal(f"memory per mapped cell <= OctoMap's after {n} frames", r["mem_ratio"] <= 1.0, f"ours / OctoMap = {r['mem_ratio']:.2f}")
    print(f"wall time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
