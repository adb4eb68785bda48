"""Fit (or just check) the oracle's ``zoedepth`` error profile against the paper's Table 1.

    python bench/calibrate_oracle.py                    # metrics of the current profile
    python bench/calibrate_oracle.py --sim              # ... also on views of real simulated flights
    python bench/calibrate_oracle.py --sim --fit        # Nelder-Mead search on those views, prints a profile
    python bench/calibrate_oracle.py --max-depth-m inf  # score all ground truth (default: <= 10 m, as eval-depth)

The analytic corridor views come from mononav_core.testing.depth.hallway_depth_set. With --sim the
ground-truth views are those of closed-loop flights of configs/default.yaml (the navigation loop
with the oracle in it, so the trajectory depends on the profile in use) in each --family, as
`mononav eval-depth` sees them (default families: straight hallway, T-intersection, curved
hallway). The fit runs on them at half resolution and minimises the miss of the families pooled
(equal weights) plus 0.3x the mean miss of each family alone. A fitted profile changes the flights
it was fitted on, so refit until the flown metrics stay put (two rounds were enough).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from mononav_core.camera import KINECT
from mononav_core.commands.eval_depth import DEFAULT_MAX_DEPTH_M
from mononav_core.depth_metrics import PAPER_ZOEDEPTH_MAV, DepthMetricsAccumulator, compute_depth_metrics
from mononav_core.testing.depth import hallway_depth_set
from mononav_depth.oracle import ZOEDEPTH_PROFILE, ErrorModel

KEYS = ("delta1", "delta2", "delta3", "rel", "rmse_m", "log10", "pcd_m")
# Parameters the search moves (the others stay as in the profile).
FREE = ("near_knee_m", "near_compression", "near_max_factor", "far_knee_m", "far_compression", "scale_log_sigma",
        "distortion_log_sigma", "blobs_per_view", "blob_log_mean", "blob_depth_gate")
FAMILIES = ("straight-hallway", "t-intersection", "curved-hallway")
# The fit samples PCD more sparsely (about 8000 points a view instead of 40000) to run ~3x
# faster; sparser clouds read PCD a few per cent higher, so the fitted profile is checked again
# at full density.
FIT_PCD_POINTS = 8000
REPO = Path(__file__).resolve().parents[1]


def evaluate(model: ErrorModel, depths, camera, seeds=range(4), max_depth_m=math.inf, pcd_points=40000, draws=0) -> dict:
    """Metrics of ``model`` on ``depths`` over independent error draws ``seeds``; give each set of
    views its own ``draws`` number, or every set sees the same realisation of the rare blobs (a
    fit then tunes itself to that realisation)."""
    acc = DepthMetricsAccumulator()
    for seed in seeds:
        for i, gt in enumerate(depths):
            est = model.apply(gt, np.random.default_rng([draws, seed, i]))
            acc.add(compute_depth_metrics(est, gt, camera, max_depth_m=max_depth_m, pcd_max_points=pcd_points))
    m = acc.mean().as_dict()
    return {k: m[k] for k in KEYS}


def loss(metrics: dict) -> float:
    """Squared misses in units of the aim: 0.05 absolute for the deltas, 15 % for the others."""
    total = 0.0
    for k in KEYS:
        if k.startswith("delta"):
            total += ((metrics[k] - PAPER_ZOEDEPTH_MAV[k]) / 0.05) ** 2
        else:
            total += ((metrics[k] - PAPER_ZOEDEPTH_MAV[k]) / (0.15 * PAPER_ZOEDEPTH_MAV[k])) ** 2
    return float(total)


def pooled(per_set: list[dict]) -> dict:
    """Mean of the metrics of equally weighted sets (one per world family)."""
    return {k: float(np.mean([m[k] for m in per_set])) for k in KEYS}


def show(name: str, metrics: dict) -> None:
    cells = "  ".join(f"{k} {metrics[k]:.3f} ({PAPER_ZOEDEPTH_MAV[k]:.2f})" for k in KEYS)
    print(f"{name}: {cells}  loss {loss(metrics):.2f}", flush=True)


def simulated_views(family: str, seed: int, frames: int) -> tuple[list[np.ndarray], object]:
    """Ground-truth depth of each view of a closed-loop flight of configs/default.yaml (pixels the
    physical camera did not see are NaN), and the view camera."""
    from mononav_core.cli import _registry
    from mononav_core.commands.eval_depth import DepthEvaluation
    from mononav_core.config import load_config
    from mononav_core.hooks import hookimpl
    from mononav_core.runner import execute_run

    class Grab(DepthEvaluation):
        def __init__(self):
            super().__init__(frames)
            self.views, self.camera = [], None

        @hookimpl
        def mononav_frame_processed(self, run, record):
            for view in record.views:
                gt = np.array(view.ground_truth_depth_m, dtype=np.float32)
                gt[~run.pipeline.retargeter.valid_mask(view.view_index)] = np.nan
                self.views.append(gt)
                self.camera = view.camera
            self.frames += 1
            if self.frames >= self.max_frames:
                run.request_stop("enough frames")

    registry = _registry()
    config = load_config(REPO / "configs" / "default.yaml", registry, [f"seed={seed}", f"vehicle.world.family={family}"])
    grab = Grab()
    execute_run(config, registry, None, extra_plugins=[grab], ground_truth_views=True, load_installed_hooks=False)
    return grab.views, grab.camera


def fit(start: ErrorModel, sets, max_depth_m, evaluations) -> ErrorModel:
    from scipy.optimize import minimize

    x0 = np.array([getattr(start, k) for k in FREE], dtype=float)

    def build(x):
        x = np.abs(x)
        kw = dict(zip(FREE, (float(v) for v in x)))
        kw["near_compression"] = min(kw["near_compression"], 1.0)
        kw["near_max_factor"] = max(kw["near_max_factor"], 1.0)
        kw["blob_depth_gate"] = max(kw["blob_depth_gate"], 1.05)
        kw["far_compression"] = min(kw["far_compression"], 1.0)
        return dataclasses.replace(start, **kw)

    calls = [0]

    def objective(x):
        per_set = [evaluate(build(x), depths, cam, seeds=range(2), max_depth_m=max_depth_m, pcd_points=FIT_PCD_POINTS, draws=k)
                   for k, (depths, cam) in enumerate(sets)]
        # The families pooled should land on Table 1; no single family should be far off.
        value = loss(pooled(per_set)) + 0.3 * float(np.mean([loss(m) for m in per_set]))
        calls[0] += 1
        if calls[0] % 10 == 0:
            print(f"  {calls[0]} evaluations, loss {value:.2f}", flush=True)
        return value

    res = minimize(objective, x0, method="Nelder-Mead", options={"maxfev": evaluations})
    return build(res.x)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim", action="store_true", help="also use views of closed-loop simulated flights")
    ap.add_argument("--family", action="append", help=f"world family for --sim (repeatable; default {', '.join(FAMILIES)})")
    ap.add_argument("--frames", type=int, default=40, help="frames per simulated flight")
    ap.add_argument("--flights", type=int, default=2, help="flights per family (seeds 0, 1, ...)")
    ap.add_argument("--max-depth-m", type=float, default=DEFAULT_MAX_DEPTH_M,
                    help=f"ignore ground truth beyond this (default {DEFAULT_MAX_DEPTH_M:g}, as eval-depth; inf: all)")
    ap.add_argument("--fit", action="store_true", help="search the FREE parameters (needs --sim)")
    ap.add_argument("--evaluations", type=int, default=200)
    args = ap.parse_args()
    full = hallway_depth_set(KINECT)
    t = time.perf_counter()
    show("analytic hallways @640x480", evaluate(ZOEDEPTH_PROFILE, full, KINECT, max_depth_m=args.max_depth_m))
    print(f"  ({time.perf_counter() - t:.1f} s)")
    if not args.sim:
        return
    sets, full_sets, current = [], [], []
    families = args.family or FAMILIES
    for family in families:
        views = []
        for seed in range(args.flights):
            flown, cam = simulated_views(family, seed, args.frames)
            views += flown
        current.append(evaluate(ZOEDEPTH_PROFILE, views, cam, seeds=range(2), max_depth_m=args.max_depth_m, draws=len(current)))
        show(f"sim {family}, {len(views)} views @{cam.width}x{cam.height}", current[-1])
        half = cam.scaled(cam.width // 2, cam.height // 2)
        sets.append(([v[::2, ::2].copy() for v in views], half))
        full_sets.append((views, cam))
    show("sim, families pooled", pooled(current))
    if args.fit:
        model = fit(ZOEDEPTH_PROFILE, sets, args.max_depth_m, args.evaluations)
        fitted = [evaluate(model, views, cam, seeds=range(2, 4), max_depth_m=args.max_depth_m, draws=k)
                  for k, (views, cam) in enumerate(full_sets)]
        for family, m in zip(families, fitted):
            show(f"fitted, sim {family}", m)
        show("fitted, families pooled", pooled(fitted))
        print({k: round(getattr(model, k), 4) for k in FREE}, flush=True)


if __name__ == "__main__":
    main()
