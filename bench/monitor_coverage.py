"""Would the collision monitor's depth envelope have seen each near surface? Per surface point,
over the union of the recent frames, as the monitor checks them.

The monitor takes a reading d to stand for a surface no nearer than d / k along its pixel's ray,
and checks the union of the ``frames`` newest frames (docs/reliability.md): a true surface point P
is missed only when *every* recent frame that sees P reads it more than k times too far. So the
per-pixel share of readings beyond k (bench/depth_over_read.py) overstates what the monitor
misses: a frame that reads a near wall far (a network's failure when a wall fills the view) is
covered by the frames before it.

Flies a config (collision monitor off) on world seeds from 1000 up; for every fused view, every
``--stride``-th pixel whose true surface is in the body's height band and nearer than
``--near-m`` is a point P (true depth, the view's pose); P is projected into each of the last
views of each union in ``--windows`` (their poses: the relative motion over at most 1.5 s), and frame j covers P at
factor k when its reading at P's pixel (or, with ``--window`` 1, the smallest reading of the 3 x 3
pixels around it: P within one pixel's angle of a covered ray) satisfies d_j / k <= z_j, P's depth
in frame j. Prints, per k and band of true depth, the share of points that no frame covers, the
share a single frame (the newest) misses, and how many frames saw each point.

    python bench/monitor_coverage.py configs/sim-compact.yaml --seeds 1000 1001
"""

from __future__ import annotations

import argparse
from collections import deque
from pathlib import Path

import numpy as np

from mononav_core.config import load_config
from mononav_core.hooks import hookimpl
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

FAMILIES = ["straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway", "open-hall-columns"]
KS = [1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 2.0, 2.3632]
BANDS_M = [(0.0, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 3.0)]


def _min3(a: np.ndarray) -> np.ndarray:
    """The smallest value over each pixel's 3 x 3 neighbourhood (edges: the pixels there are)."""
    p = np.pad(a, 1, constant_values=np.inf)
    out = a.copy()
    for i in range(3):
        for j in range(3):
            out = np.minimum(out, p[i:i + a.shape[0], j:j + a.shape[1]])
    return out


class Coverage:
    """Hook plugin: per near in-band point, its true depth and, per recent frame that sees it, the
    ratio d_j / z_j (the factor k at which frame j would just cover it)."""

    def __init__(self, windows: list[tuple[int, float]], near_m: float, band_m: float, stride: int, window: int):
        self.windows, self.near_m, self.band_m = windows, near_m, band_m
        self.stride, self.window = stride, window
        self.recent: deque = deque(maxlen=max(n for n, _ in windows))
        self.g: list[np.ndarray] = []
        # Per window (frames, age): the smallest d_j / z_j over its recent frames (inf: none sees P).
        self.best: dict[tuple[int, float], list[np.ndarray]] = {w: [] for w in windows}
        self.newest: list[np.ndarray] = []  # the same for the newest frame alone (P's own pixel)
        self.seen_by: list[np.ndarray] = []

    @hookimpl
    def mononav_frame_processed(self, run, record):
        for view, depth in zip(record.views, record.depths):
            g = view.ground_truth_depth_m
            if g is None:
                continue
            cam = depth.camera
            d = depth.depth_m.astype(np.float64)
            with np.errstate(invalid="ignore"):
                d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
            entry = (view.timestamp_s, view.T_world_camera.astype(np.float64), d, _min3(d) if self.window else d, cam)
            self.recent.append(entry)
            g = g.astype(np.float64)
            vv, uu = np.mgrid[0:g.shape[0], 0:g.shape[1]]
            y_n = (vv - cam.cy) / cam.fy
            x_n = (uu - cam.cx) / cam.fx
            with np.errstate(invalid="ignore"):
                m = np.isfinite(g) & (g > 0) & (g < self.near_m) & (np.abs(g * y_n) < self.band_m)
            m &= ((vv + uu) % self.stride) == 0
            if not m.any():
                continue
            P_cam = np.stack([x_n[m] * g[m], y_n[m] * g[m], g[m], np.ones(int(m.sum()))], 1)
            P_world = P_cam @ view.T_world_camera.T
            best = {w: np.full(len(P_cam), np.inf) for w in self.windows}
            seen = np.zeros(len(P_cam), dtype=np.int64)
            newest = np.full(len(P_cam), np.inf)
            first = self.windows[0]
            for back, (t_s, T_wc, d_j, dmin_j, cam_j) in enumerate(reversed(self.recent)):
                age_s = view.timestamp_s - t_s
                p = P_world @ np.linalg.inv(T_wc).T
                z = p[:, 2]
                front = z > 0.05
                u = np.full(len(z), -1.0)
                v = np.full(len(z), -1.0)
                u[front] = cam_j.fx * p[front, 0] / z[front] + cam_j.cx
                v[front] = cam_j.fy * p[front, 1] / z[front] + cam_j.cy
                ui, vi = np.round(u).astype(int), np.round(v).astype(int)
                inside = front & (ui >= 0) & (ui < cam_j.width) & (vi >= 0) & (vi < cam_j.height)
                ratio = np.full(len(z), np.inf)
                ratio[inside] = dmin_j[vi[inside], ui[inside]] / z[inside]
                for w in self.windows:
                    if back < w[0] and age_s <= w[1]:
                        best[w] = np.minimum(best[w], ratio)
                if back < first[0] and age_s <= first[1]:
                    seen += inside
                if t_s == view.timestamp_s:
                    newest = np.where(inside, d_j[np.clip(vi, 0, cam_j.height - 1), np.clip(ui, 0, cam_j.width - 1)] / np.where(inside, z, 1.0), np.inf)
            self.g.append(g[m].astype(np.float32))
            for w in self.windows:
                self.best[w].append(best[w].astype(np.float32))
            self.newest.append(newest.astype(np.float32))
            self.seen_by.append(seen.astype(np.int8))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--families", nargs="+", default=FAMILIES)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001])
    ap.add_argument("--max-time-s", type=float, default=30.0)
    ap.add_argument("--windows", nargs="+", default=["6:1.5"],
                    help="FRAMES:MAX_AGE_S of the union, the first as the monitor's (frames 6, max_frame_age_s 1.5)")
    ap.add_argument("--near-m", type=float, default=3.0)
    ap.add_argument("--band-m", type=float, default=0.25)
    ap.add_argument("--stride", type=int, default=3)
    ap.add_argument("--window", type=int, choices=[0, 1], default=0, help="1: the 3 x 3 smallest reading")
    ap.add_argument("--save", type=Path)
    args = ap.parse_args()
    if min(args.seeds) < 1000:
        ap.error("seeds from 1000 up only (0-999 may have been trained on)")
    registry = PluginRegistry()
    windows = [(int(w.split(":")[0]), float(w.split(":")[1])) for w in args.windows]
    cov = Coverage(windows, args.near_m, args.band_m, args.stride, args.window)
    for family in args.families:
        for seed in args.seeds:
            config = load_config(args.config, registry, overrides=[
                *args.overrides, f"vehicle.world.family={family}", f"seed={seed}", "run.collision_monitor=off",
                f"run.max_time_s={args.max_time_s}"])
            summary, _ = execute_run(config, registry, None, extra_plugins=[cov], load_installed_hooks=False,
                                     ground_truth_views=True)
            print(f"flew {family} seed {seed}: {summary['outcome']}", flush=True)
    g, newest = (np.concatenate(x).astype(np.float64) for x in (cov.g, cov.newest))
    seen = np.concatenate(cov.seen_by)
    bests = {w: np.concatenate(cov.best[w]).astype(np.float64) for w in windows}
    if args.save is not None:
        np.savez_compressed(args.save, g=g, newest=newest, seen=seen,
                            **{f"best_{n}_{a:g}": b for (n, a), b in bests.items()})
    print(f"\n{len(g)} near in-band points (true depth < {args.near_m} m, within {args.band_m} m of the camera's "
          f"height); frames seeing each: median {np.median(seen):.0f}, share seen by 1 only {np.mean(seen == 1):.3f}")
    for (n, age), best in bests.items():
        print(f"\nshare of points no frame of the union ({n} frames, at most {age:g} s old) covers / the newest "
              "frame alone misses:\n")
        print("| true depth m | points | " + " | ".join(f"k {k:g}" for k in KS) + " |")
        print("|---|---|" + "---|" * len(KS))
        for lo, hi in [(0.0, args.near_m), *BANDS_M]:
            s = (g >= lo) & (g < hi)
            if s.sum() < 100:
                continue
            cells = " | ".join(f"{np.mean(best[s] > k):.1e} / {np.mean(newest[s] > k):.1e}" for k in KS)
            print(f"| {lo:g}-{hi:g} | {s.sum()} | {cells} |")


if __name__ == "__main__":
    main()
