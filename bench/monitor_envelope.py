"""How often the collision monitor's depth envelope over-estimates the distance to a near surface.

Flies configs/default.yaml (collision monitor off, so the flights are the same whatever the
envelope) and, for every fused view, pairs the oracle's ZoeDepth-profile reading d with the true
z-depth g of the same pixel, for pixels whose surface is nearer than 2 m and within 0.25 m of the
camera's height (what the monitor's height band can meet). For each envelope it prints, per band
of true depth, the share of pixels whose nearest admissible depth exceeds the truth (the
clearance would be over-estimated by that pixel alone, in one frame) and the median ratio.

    python bench/monitor_envelope.py                          # straight-hallway and dead-end, seeds 0-1, 20 s each
    python bench/monitor_envelope.py --families t-intersection --seeds 0 1 2 --max-time-s 30
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mononav_core.collision_monitor import CollisionMonitorSettings, nearest_surface_m, resolve_law
from mononav_core.config import load_config
from mononav_core.hooks import hookimpl
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

REPO = Path(__file__).resolve().parents[1]
BANDS_M = [(0.0, 0.5), (0.5, 0.8), (0.8, 1.2), (1.2, 2.0)]


class PixelPairs:
    """Hook plugin: (true depth, reading) of the pixels near the camera's height, every 7th."""

    def __init__(self):
        self.rows = []

    @hookimpl
    def mononav_frame_processed(self, run, record):
        for view, depth in zip(record.views, record.depths):
            g = view.ground_truth_depth_m
            if g is None:
                continue
            d = depth.depth_m.astype(np.float64)
            cam = depth.camera
            y_n = (np.arange(g.shape[0])[:, None] - cam.cy) / cam.fy
            with np.errstate(invalid="ignore"):
                m = np.isfinite(g) & np.isfinite(d) & (d > 0) & (g < 2.0) & (np.abs(g * y_n) < 0.25)
            self.rows.append(np.stack([g[m], d[m]], 1)[::7])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--families", nargs="+", default=["straight-hallway", "dead-end"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--max-time-s", type=float, default=20.0)
    args = ap.parse_args()
    registry = PluginRegistry()
    pairs = PixelPairs()
    for family in args.families:
        for seed in args.seeds:
            config = load_config(REPO / "configs" / "default.yaml", registry, overrides=[
                f"vehicle.world.family={family}", f"seed={seed}", "run.collision_monitor=off",
                f"run.max_time_s={args.max_time_s}"])
            summary, _ = execute_run(config, registry, None, extra_plugins=[pairs], load_installed_hooks=False)
            print(f"flew {family} seed {seed}: {summary['outcome']}", flush=True)
    a = np.concatenate(pairs.rows)
    g, d = a[:, 0], a[:, 1]
    s = CollisionMonitorSettings()
    from mononav_depth.oracle import ZOEDEPTH_PROFILE, envelope_of

    law = resolve_law(s, envelope_of(ZOEDEPTH_PROFILE, "oracle zoedepth"))  # what the monitor applies to the oracle
    envelopes = {
        f"d / {law.k:.2f}": d / law.k,
        "the monitor's default: min(d / k, near-law^-1(d))": np.minimum(
            d / law.k, nearest_surface_m(d, s.depth_law_margin, law.knee_m, law.exponent, law.max_factor)),
    }
    print(f"{len(g)} pixel pairs")
    for name, nearest in envelopes.items():
        print(f"\nenvelope {name}")
        print("| true depth m | pixels | over-estimated | median nearest / true |")
        print("|---|---|---|---|")
        for lo, hi in BANDS_M:
            k = (g >= lo) & (g < hi)
            if k.any():
                print(f"| {lo}-{hi} | {k.sum()} | {np.mean(g[k] < nearest[k]):.3f} | {np.median(nearest[k] / g[k]):.2f} |")


if __name__ == "__main__":
    main()
