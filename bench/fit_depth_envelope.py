"""Measure a depth estimator's error envelope on simulated flights, against its declared one.

Flies a config (collision monitor off, so the flights do not depend on the envelope) on world
seeds the training never used (1000 up), pairs every 5th pixel's reading d with the true z-depth
g (up to ``--max-depth-m``), and prints:

- the declared envelope (the estimator's ``error_envelope``) and its coverage: the share of pixels
  whose truth lies inside what the monitor (4 sigma) and carving (3 sigma) allow, overall and in
  bands of true depth (what is outside is what each consumer would get wrong from that pixel
  alone, in one frame);
- the normal-equivalent log sigma of log(d / g) at the 95th and 99th percentiles of |log(d / g)|
  (q / 1.960 and q / 2.576), and the median bias: the figures to declare for an estimator without
  a near-field law.

    python bench/fit_depth_envelope.py configs/sim-compact.yaml --seeds 1000 1001
    python bench/fit_depth_envelope.py configs/default.yaml --families straight-hallway --seeds 1000
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mononav_core.config import load_config
from mononav_core.hooks import hookimpl
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

BANDS_M = [(0.0, 0.8), (0.8, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, 10.0)]
FAMILIES = ["straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway", "open-hall-columns"]


class PixelPairs:
    """Hook plugin: (true depth, reading) of every ``stride``-th valid pixel of each fused view."""

    def __init__(self, max_depth_m: float, stride: int = 5):
        self.max_depth_m, self.stride, self.rows = max_depth_m, stride, []
        self.envelope = None

    @hookimpl
    def mononav_frame_processed(self, run, record):
        self.envelope = run.components.depth_envelope
        for view, depth in zip(record.views, record.depths):
            g = view.ground_truth_depth_m
            if g is None:
                continue
            d = depth.depth_m.astype(np.float64)
            with np.errstate(invalid="ignore"):
                m = np.isfinite(g) & np.isfinite(d) & (d > 0) & (g > 0) & (g < self.max_depth_m)
            self.rows.append(np.stack([g[m], d[m]], 1)[:: self.stride])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--families", nargs="+", default=FAMILIES)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000, 1001])
    ap.add_argument("--max-time-s", type=float, default=30.0)
    ap.add_argument("--max-depth-m", type=float, default=10.0)
    args = ap.parse_args()
    registry = PluginRegistry()
    pairs = PixelPairs(args.max_depth_m)
    for family in args.families:
        for seed in args.seeds:
            config = load_config(args.config, registry, overrides=[
                *args.overrides, f"vehicle.world.family={family}", f"seed={seed}", "run.collision_monitor=off",
                f"run.max_time_s={args.max_time_s}"])
            summary, _ = execute_run(config, registry, None, extra_plugins=[pairs], load_installed_hooks=False,
                                       ground_truth_views=True)
            print(f"flew {family} seed {seed}: {summary['outcome']}", flush=True)
    a = np.concatenate(pairs.rows)
    g, d = a[:, 0], a[:, 1]
    env = pairs.envelope
    log_err = np.log(d / g)
    q95, q99 = np.quantile(np.abs(log_err), [0.95, 0.99])
    print(f"\n{len(g)} pixel pairs, true depth < {args.max_depth_m} m")
    print(f"declared: {env.describe()}")
    print(f"measured log(d / g): median {np.median(log_err):+.3f}; normal-equivalent sigma at p95 {q95 / 1.960:.3f}, "
          f"at p99 {q99 / 2.576:.3f}")
    print("\n| true depth m | pixels | monitor (4 sigma): truth nearer than allowed | carving (3 sigma): reading "
          "beyond the largest allowed | median d / g |")
    print("|---|---|---|---|---|")
    nearest = env.nearest_surface_m(d, 4.0)
    largest = env.largest_reading_m(g, 3.0)
    for lo, hi in [(0.0, args.max_depth_m), *BANDS_M]:
        k = (g >= lo) & (g < hi)
        if k.any():
            print(f"| {lo:g}-{hi:g} | {k.sum()} | {np.mean(g[k] < nearest[k]):.4f} | {np.mean(d[k] > largest[k]):.4f} | "
                  f"{np.median(d[k] / g[k]):.3f} |")


if __name__ == "__main__":
    main()
