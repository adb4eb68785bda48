"""Speed of the ``multiview`` depth estimator at 320x240, against the bare plane-sweep warps.

    python bench/bench_multiview.py                 # default params, 2 sources, 64 planes
    python bench/bench_multiview.py --repeats 10 --set hypotheses=48 --set source_views=1 --set min_confirming_sources=1
    python bench/bench_multiview.py --map-slice RUN_DIR [--dataset DIR]   # docs picture, see below
    python bench/bench_multiview.py --pose-errors      # valid / wrong pixels under pose errors

The scene is the analytic textured hallway of mononav_depth.mvs_synthetic seen while flying
forward 0.1 m per frame. The baseline, measured in the same process, is the irreducible part
of a plane sweep: one cv2.warpPerspective per plane and source, with nothing else; the ratio
says how much the cost, the aggregation and the validity tests add on top. The machine is
shared: the load average is printed with the figures (the time is the best of the repeats).

``--map-slice RUN_DIR`` is a helper for docs/multiview.md, not a timing: it draws the occupied
cells of ``RUN_DIR/map_occupied.ply`` (written by ``mononav reconstruct`` or ``mononav run``)
between two heights, so walls stand out from floor and ceiling, with the camera path of a
MonoNav ``--dataset`` folder, into ``RUN_DIR/top_down_slice.png``, and prints a few figures.

``--pose-errors`` prints, for a textured plane 2.5 m away seen at 160x120 from two sources,
the share of pixels with depth and the share of the image with depth off by more than 10 %
when one source's pose is wrong by a rotation or a shift, with two sources and with one.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from mononav_core.camera import PinholeCamera
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import pose_2d
from mononav_core.types import View
from mononav_depth.multiview import MultiViewParams, MultiViewStereoDepth
from mononav_depth.mvs_cost import inverse_depth_hypotheses, plane_sweep_homographies
from mononav_depth.mvs_sources import choose_sources
from mononav_depth.mvs_synthetic import hallway_planes, render


def parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def make_views(camera: PinholeCamera, count: int):
    planes = hallway_planes()
    views, truths = [], []
    for i in range(count):
        T = pose_2d(0.1 * i, 0.02 * np.sin(i), 1.2, 0.01 * np.cos(i)) @ T_BODY_CAMERA_FORWARD
        image, depth = render(camera, T, planes)
        views.append(View(image, camera, T, 0.25 * i, frame_index=i))
        truths.append(depth)
    return views, truths


def best_time(fn, repeats: int) -> tuple[float, float]:
    """Best wall time and the process CPU time of that repeat (CPU time is less affected by
    other processes competing for the cores; with cv2's threads it can exceed wall time)."""
    best, cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return best, cpu


def map_slice(run_dir: Path, dataset: Path | None, z_range_m: tuple[float, float]) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mononav_core.frames import mononav_pose_to_T_world_camera
    from mononav_core.open3d_loader import import_open3d

    o3d = import_open3d()
    ply = run_dir / "map_occupied.ply"
    if not ply.is_file():
        raise SystemExit(f"{ply}: not found (run mononav reconstruct or mononav run first)")
    points = np.asarray(o3d.io.read_point_cloud(str(ply)).points)
    lo, hi = z_range_m
    wall = points[(points[:, 2] >= lo) & (points[:, 2] <= hi)]
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.scatter(wall[:, 0], wall[:, 1], s=1, c="k", label=f"occupied, {lo:g}-{hi:g} m high")
    if dataset is not None:
        files = sorted((dataset / "crazyflie-poses").glob("*.pose.txt"))
        path = np.array([mononav_pose_to_T_world_camera(np.loadtxt(f))[:3, 3] for f in files])
        ax.plot(path[:, 0], path[:, 1], "tab:blue", label="camera path")
        ax.plot(path[0, 0], path[0, 1], "go", label="start")
        print(f"camera height over the path: {np.median(path[:, 2]):.2f} m (median)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("world x (m, start heading)")
    ax.set_ylabel("world y (m, left)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"{run_dir.name}: occupied cells between {lo:g} and {hi:g} m")
    out = run_dir / "top_down_slice.png"
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"occupied cells: {len(points)}, of them {len(wall)} between {lo:g} and {hi:g} m; wrote {out}")
    return 0


def pose_errors() -> int:
    from mononav_core.geometry import make_transform, rotation_x, rotation_y
    from mononav_depth.mvs_synthetic import TexturedPlane

    camera = PinholeCamera(160, 120, 80.0, 80.0, 79.5, 59.5)
    plane = [TexturedPlane((0, 0, 1), 2.5, (1, 0, 0), cell_m=0.06)]

    def view(T, i):
        image, depth = render(camera, T, plane)
        return View(image, camera, T, 0.1 * i, frame_index=i), depth

    ref, gt = view(np.eye(4), 2)
    left, _ = view(make_transform(None, (-0.25, 0.0, 0.0)), 0)
    other, _ = view(make_transform(None, (-0.12, 0.05, -0.1)), 1)
    two = MultiViewStereoDepth(MultiViewParams(resolution=(160, 120)))
    one = MultiViewStereoDepth(MultiViewParams(resolution=(160, 120), min_confirming_sources=1))
    errors = {"none": np.eye(4)}
    for deg in (0.5, 1.0, 2.0, 4.0):
        errors[f"yaw {deg:g} deg"] = make_transform(rotation_y(np.radians(deg)))
        errors[f"pitch {deg:g} deg"] = make_transform(rotation_x(np.radians(deg)))
    errors["shift 6 cm"] = make_transform(None, (0.06, 0.0, 0.0))
    print("two sources with the defaults; one source with min_confirming_sources=1 (the default refuses it)")
    print(f"{'pose error':<16} {'2 sources: valid':>17} {'wrong':>7}   {'1 source: valid':>16} {'wrong':>7}")
    for name, E in errors.items():
        row = []
        # Two sources: the second one's pose is wrong; one source: the lateral one's is.
        for est, sources in ((two, (left, other)), (one, (left,))):
            wrong_view = sources[-1]
            bad = View(wrong_view.image, camera, wrong_view.T_world_camera @ E, wrong_view.timestamp_s,
                       frame_index=wrong_view.frame_index)
            depth = est.estimate(ref, list(sources[:-1]) + [bad]).depth_m
            ok = np.isfinite(depth)
            wrong = np.sum(np.abs(depth[ok] - gt[ok]) / gt[ok] > 0.1) / depth.size
            row += [ok.mean(), wrong]
        print(f"{name:<16} {row[0]:>17.3f} {row[1]:>7.3f}   {row[2]:>16.3f} {row[3]:>7.3f}")
    print("valid = share of the image with depth; wrong = share of the image with depth off by > 10 %")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a MultiViewParams override")
    ap.add_argument("--map-slice", type=Path, metavar="RUN_DIR", help="draw a height slice of a run's map instead")
    ap.add_argument("--dataset", type=Path, help="with --map-slice: a MonoNav dataset whose camera path to draw")
    ap.add_argument("--z-range-m", type=float, nargs=2, default=(0.3, 1.7), metavar=("LOW", "HIGH"))
    ap.add_argument("--pose-errors", action="store_true", help="valid and wrong pixels under pose errors instead")
    args = ap.parse_args(argv)
    if args.pose_errors:
        return pose_errors()
    if args.map_slice is not None:
        return map_slice(args.map_slice, args.dataset, tuple(args.z_range_m))
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        overrides[key] = parse_value(value)
    params = MultiViewParams(**overrides)
    w, h = params.resolution
    camera = PinholeCamera(w, h, w / 2.0, w / 2.0, (w - 1) / 2.0, (h - 1) / 2.0)  # 90 deg horizontal
    views, truths = make_views(camera, params.history_frames + 1)
    ref, history, gt = views[-1], views[:-1], truths[-1]
    est = MultiViewStereoDepth(params)

    # Baseline: the warps alone, for the same sources and planes.
    sources = choose_sources(ref, history, params.source_views, params.min_baseline_m, params.max_baseline_m,
                             params.target_baseline_m, params.max_view_angle_deg)
    depths = inverse_depth_hypotheses(params.min_depth_m, params.max_depth_m, params.hypotheses)
    gray = cv2.cvtColor(ref.image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    homographies = [plane_sweep_homographies(camera, camera, s.T_source_reference, depths) for s in sources]

    def warps_only():
        for Hs in homographies:
            for H in Hs:
                cv2.warpPerspective(gray, H, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)

    est.estimate(ref, history)  # warm-up (ray tables, allocator)
    t_estimate, cpu_estimate = best_time(lambda: est.estimate(ref, history), args.repeats)
    t_warps, _ = best_time(warps_only, args.repeats)
    depth = est.estimate(ref, history).depth_m
    ok = np.isfinite(depth) & np.isfinite(gt)
    ratio = np.maximum(depth[ok] / gt[ok], gt[ok] / depth[ok])
    load1, load5, _ = os.getloadavg()
    print(f"resolution {w}x{h}, hypotheses {params.hypotheses}, sources used {len(sources)}, cores {os.cpu_count()}, "
          f"cv2 threads {cv2.getNumThreads()}")
    print(f"load average (1 min, 5 min): {load1:.2f}, {load5:.2f}")
    print(f"multiview estimate: {t_estimate * 1e3:.1f} ms  -> {1.0 / t_estimate:.2f} frames/s (best of {args.repeats}); "
          f"process CPU time of that call {cpu_estimate * 1e3:.1f} ms")
    print(f"baseline, warps only ({len(sources) * params.hypotheses} warpPerspective): {t_warps * 1e3:.1f} ms; "
          f"estimate / baseline = {t_estimate / t_warps:.2f}")
    print(f"valid share {np.isfinite(depth).mean():.3f}; over valid pixels delta1 {np.mean(ratio < 1.25):.3f}, "
          f"abs rel {np.mean(np.abs(depth[ok] - gt[ok]) / gt[ok]):.3f}")
    print(f"target >= 2 frames/s: {'met' if 1.0 / t_estimate >= 2.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
