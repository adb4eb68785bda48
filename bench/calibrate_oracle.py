"""Fit (or just check) the oracle's ``zoedepth`` error profile against the paper's Table 1.

    python bench/calibrate_oracle.py            # metrics of the current profile
    python bench/calibrate_oracle.py --fit      # Nelder-Mead search, prints a new profile

The metrics are computed on analytic corridor views (mononav_core.testing.depth.hallway_depth_set)
and, with --sim, on the simulator's hallways when the `sim` vehicle is installed.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from mononav_core.camera import KINECT
from mononav_core.depth_metrics import PAPER_ZOEDEPTH_MAV, DepthMetricsAccumulator, compute_depth_metrics
from mononav_core.testing.depth import hallway_depth_set
from mononav_depth.oracle import ZOEDEPTH_PROFILE, ErrorModel

KEYS = ("delta1", "delta2", "delta3", "rel", "rmse_m", "log10", "pcd_m")
# Parameters the search moves (the others stay as in the profile).
FREE = ("compression", "scale_log_mean", "scale_log_sigma", "distortion_log_sigma", "pixel_log_sigma",
        "blobs_per_view", "blob_log_mean")


def evaluate(model: ErrorModel, depths, camera, seeds=range(4)) -> dict:
    acc = DepthMetricsAccumulator()
    for seed in seeds:
        for i, gt in enumerate(depths):
            est = model.apply(gt, np.random.default_rng([seed, i]))
            acc.add(compute_depth_metrics(est, gt, camera))
    m = acc.mean().as_dict()
    return {k: m[k] for k in KEYS}


# RMSE and PCD depend on the scenes' depth range and point density more than the other
# metrics, so they weigh less in the fit.
WEIGHTS = {"delta1": 1.0, "delta2": 1.0, "delta3": 1.0, "rel": 1.0, "rmse_m": 0.5, "log10": 1.0, "pcd_m": 0.3}


def loss(metrics: dict) -> float:
    return float(sum(WEIGHTS[k] * ((metrics[k] - PAPER_ZOEDEPTH_MAV[k]) / PAPER_ZOEDEPTH_MAV[k]) ** 2 for k in KEYS))


def show(name: str, metrics: dict) -> None:
    cells = "  ".join(f"{k} {metrics[k]:.3f} ({PAPER_ZOEDEPTH_MAV[k]:.2f})" for k in KEYS)
    print(f"{name}: {cells}  loss {loss(metrics):.4f}")


def fit(start: ErrorModel, depths, camera) -> ErrorModel:
    from scipy.optimize import minimize

    x0 = np.array([getattr(start, k) for k in FREE], dtype=float)

    def build(x):
        x = np.maximum(x, 0.0)
        x[0] = min(max(x[0], 0.5), 1.0)
        return dataclasses.replace(start, **dict(zip(FREE, (float(v) for v in x))))

    calls = [0]

    def objective(x):
        value = loss(evaluate(build(x), depths, camera, seeds=range(2)))
        calls[0] += 1
        if calls[0] % 25 == 0:
            print(f"  {calls[0]} evaluations, loss {value:.4f}", flush=True)
        return value

    res = minimize(objective, x0, method="Nelder-Mead", options={"maxfev": 90, "xatol": 1e-3, "fatol": 1e-4})
    return build(res.x)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--width", type=int, default=160, help="camera width used for the fit (Kinect scaled)")
    args = ap.parse_args()
    full = hallway_depth_set(KINECT)
    t = time.perf_counter()
    show("profile @640x480", evaluate(ZOEDEPTH_PROFILE, full, KINECT))
    print(f"  ({time.perf_counter() - t:.1f} s)")
    if args.fit:
        cam = KINECT.scaled(args.width, args.width * 3 // 4)
        small = hallway_depth_set(cam)
        model = fit(ZOEDEPTH_PROFILE, small, cam)
        show(f"fitted @{cam.width}x{cam.height}", evaluate(model, small, cam))
        show("fitted @640x480", evaluate(model, full, KINECT))
        print({k: round(getattr(model, k), 4) for k in FREE}, flush=True)


if __name__ == "__main__":
    main()
