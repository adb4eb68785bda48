"""The far side of a depth estimator's error where the collision monitor can meet it: how much too
far a reading may be for surfaces in the body's height band, by band of reading.

Both consumers of a declared error envelope read only its far side: the monitor takes a reading d
to stand for a surface no nearer than d / k (it is wrong only where the truth g < d / k, i.e. the
reading is more than k times too far), and carving votes a cell free only where a reading exceeds
k' times its depth (wrong only for a reading too far). A symmetric summary (sigma of |log(d / g)|)
also carries the near side (readings too near), which neither consumer needs.

Flies a config (collision monitor off, so the flights do not depend on any envelope) on world
seeds from 1000 up (never trained on), keeps every ``--stride``-th pixel whose true surface lies
within ``--band-m`` of the camera's height and nearer than ``--max-depth-m`` (what the body can
meet), and prints the quantiles of the over-read r = d / g per band of reading d, overall and as
the worst per-frame quantile (how the errors gather in one frame), with the share of pixels
outside a factor k for the declared envelope's k and for the quantiles found. ``--save`` keeps
the pixel pairs (npz) so a second look needs no second flight.

    python bench/depth_over_read.py configs/sim-compact.yaml --seeds 1000 1001 --save /tmp/over_read.npz
    python bench/depth_over_read.py --load /tmp/over_read.npz --k 1.5
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mononav_core.config import load_config
from mononav_core.hooks import hookimpl
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

FAMILIES = ["straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway", "open-hall-columns"]
READING_BANDS_M = [(0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 6.0), (6.0, 10.0)]
QUANTILES = [0.99, 0.999, 0.9999, 1.0]


class BandPairs:
    """Hook plugin: per tile size b (pixels), (true depth, reading, view number) of each b x b tile
    of each fused view: the tile's smallest reading against its smallest true depth (the monitor
    reduces a view to tiles this way: one tile of ``block_angle_rad``), for the tiles whose nearest
    true surface lies in the band."""

    def __init__(self, band_m: float, max_depth_m: float, stride: int, tiles: list[int]):
        self.band_m, self.max_depth_m, self.stride, self.tiles = band_m, max_depth_m, stride, tiles
        self.rows: dict[int, list[np.ndarray]] = {b: [] for b in tiles}
        self.frames = 0
        self.envelope = None

    @hookimpl
    def mononav_frame_processed(self, run, record):
        self.envelope = run.components.depth_envelope
        for view, depth in zip(record.views, record.depths):
            g = view.ground_truth_depth_m
            if g is None:
                continue
            cam = depth.camera
            d = depth.depth_m.astype(np.float64)
            g = g.astype(np.float64)
            with np.errstate(invalid="ignore"):
                ok = np.isfinite(g) & np.isfinite(d) & (d > 0) & (g > 0)
            # The truth's height above the camera per pixel (optical y: down).
            y_n = (np.arange(g.shape[0])[:, None] - cam.cy) / cam.fy
            for b in self.tiles:
                gi = np.where(ok, g, np.inf)
                di = np.where(ok, d, np.inf)
                h, w = (g.shape[0] // b) * b, (g.shape[1] // b) * b
                gt = gi[:h, :w].reshape(h // b, b, w // b, b)
                dt = di[:h, :w].reshape(h // b, b, w // b, b)
                gmin = gt.min(axis=(1, 3))
                dmin = dt.min(axis=(1, 3))
                # The height of each tile's nearest true point.
                idx = gt.transpose(0, 2, 1, 3).reshape(h // b, w // b, b * b).argmin(axis=2)
                rows = np.arange(h // b)[:, None] * b + idx // b
                height = gmin * y_n[rows, 0]
                with np.errstate(invalid="ignore"):
                    m = np.isfinite(gmin) & np.isfinite(dmin) & (gmin < self.max_depth_m) & (np.abs(height) < self.band_m)
                if b == 1 and self.stride > 1:
                    m &= (np.add.outer(np.arange(m.shape[0]), np.arange(m.shape[1])) % self.stride) == 0
                frame = np.full(int(m.sum()), self.frames, dtype=np.float64)
                self.rows[b].append(np.stack([gmin[m], dmin[m], frame], 1).astype(np.float32))
            self.frames += 1


def fly(args) -> tuple[dict[int, np.ndarray], str]:
    registry = PluginRegistry()
    pairs = BandPairs(args.band_m, args.max_depth_m, args.stride, args.tiles)
    for family in args.families:
        for seed in args.seeds:
            config = load_config(args.config, registry, overrides=[
                *args.overrides, f"vehicle.world.family={family}", f"seed={seed}", "run.collision_monitor=off",
                f"run.max_time_s={args.max_time_s}"])
            summary, _ = execute_run(config, registry, None, extra_plugins=[pairs], load_installed_hooks=False,
                                     ground_truth_views=True)
            print(f"flew {family} seed {seed}: {summary['outcome']}, {pairs.frames} views so far", flush=True)
    env = pairs.envelope
    return ({b: np.concatenate(rows) for b, rows in pairs.rows.items()},
            f"{env.describe()}" if env is not None else "")


def report(a: np.ndarray, ks: list[float]) -> None:
    g, d, frame = a[:, 0].astype(np.float64), a[:, 1].astype(np.float64), a[:, 2].astype(np.int64)
    r = d / g
    print(f"{len(g)} in-band pixel pairs from {len(np.unique(frame))} views; over-read r = d / g "
          f"(median {np.median(r):.3f}; share with r > 1: {np.mean(r > 1):.3f})")
    head = " | ".join(f"r p{100 * q:g}" for q in QUANTILES)
    outside = " | ".join(f"r > {k:g}" for k in ks)
    print(f"\n| reading d m | pixels | {head} | worst view's p99 | {outside} |")
    print("|---|---|" + "---|" * (len(QUANTILES) + 1 + len(ks)))
    for lo, hi in [(0.0, 10.0), *READING_BANDS_M]:
        sel = (d >= lo) & (d < hi)
        if sel.sum() < 100:
            continue
        qs = np.quantile(r[sel], QUANTILES)
        # The worst view: the largest per-view p99 among views with at least 50 pixels in the band.
        per_view = []
        fs = frame[sel]
        rs = r[sel]
        order = np.argsort(fs, kind="stable")
        fs, rs = fs[order], rs[order]
        bounds = np.flatnonzero(np.diff(fs)) + 1
        for chunk in np.split(rs, bounds):
            if len(chunk) >= 50:
                per_view.append(np.quantile(chunk, 0.99))
        worst = max(per_view) if per_view else float("nan")
        cells = " | ".join(f"{q:.3f}" for q in qs)
        out = " | ".join(f"{np.mean(rs > k):.2e}" for k in ks)
        print(f"| {lo:g}-{hi:g} | {sel.sum()} | {cells} | {worst:.3f} | {out} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path, nargs="?")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--families", nargs="+", default=FAMILIES)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001])
    ap.add_argument("--max-time-s", type=float, default=30.0)
    ap.add_argument("--max-depth-m", type=float, default=10.0)
    ap.add_argument("--band-m", type=float, default=0.25, help="true surface within this of the camera's height")
    ap.add_argument("--stride", type=int, default=2, help="every stride-th single pixel (tiles of 1 only)")
    ap.add_argument("--tiles", type=int, nargs="+", default=[1, 2, 3, 4], help="tile sizes in pixels")
    ap.add_argument("--k", dest="ks", type=float, action="append", default=[], help="also print the share beyond k")
    ap.add_argument("--save", type=Path)
    ap.add_argument("--load", type=Path)
    args = ap.parse_args()
    if args.load is not None:
        with np.load(args.load) as f:
            tiles = {int(k[len("tile"):]): f[k] for k in f.files}
    else:
        if args.config is None:
            ap.error("a config to fly, or --load")
        if min(args.seeds) < 1000:
            ap.error("seeds from 1000 up only (0-999 may have been trained on)")
        tiles, declared = fly(args)
        print(f"declared: {declared}")
        if args.save is not None:
            np.savez_compressed(args.save, **{f"tile{b}": a for b, a in tiles.items()})
    for b, a in sorted(tiles.items()):
        print(f"\n## tiles of {b} x {b} px")
        report(a, args.ks or [1.2, 1.5, 2.3632])


if __name__ == "__main__":
    main()
