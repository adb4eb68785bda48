"""Frames per second of the compact depth estimator per backend, against torch fp32 eager.

    python bench/bench_compact_depth.py [--model FOLDER] [--frames 200] [--threads 0] [--startup]

Every backend/precision runs the same model on the same views in this one process, interleaved
in rounds so that machine load hits all of them alike; printed per setting: start-up time (load
+ export/compile, the export cache in a fresh temporary folder so the first start is measured),
median and p90 per-frame time of ``estimate`` (pre- and post-processing included), frames per
second, the ratio to torch fp32 eager and the largest relative depth difference from it. The
issue's goal: >= 15 frames per second at the model's input size on 2 cores. Without --model it
times the model shipped with mononav-depth. Every setting runs at the model's one input size,
so every ratio compares equal input sizes.

``--startup`` adds, per setting, two fresh processes (``bench_depth.py --probe``): a cold start
(empty export cache: the export child runs) and a warm one (the same cache), with the seconds to
construct the estimator, the resident memory after one estimate and the process peak (start-up
and memory are per-process figures; the throughput ratios above stay in one process).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from mononav_core.interfaces import Context
from mononav_core.testing.depth import make_view
from mononav_depth.compact.estimator import CompactDepthEstimator
from mononav_depth.inference_backends import bf16_available, cpu_bf16_report

SETTINGS = [("torch", "fp32"), ("torch", "bf16"), ("onnxruntime", "fp32"), ("onnxruntime", "int8"),
            ("openvino", "fp32"), ("openvino", "bf16"), ("openvino", "int8")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None, help="model folder (default: the shipped model)")
    ap.add_argument("--frames", type=int, default=200, help="frames per setting")
    ap.add_argument("--threads", type=int, default=0, help="inference threads (0: backend default)")
    ap.add_argument("--startup", action="store_true", help="also cold/warm start-up and resident memory, fresh processes")
    args = ap.parse_args()
    print(f"CPU: {cpu_bf16_report()}")
    cache = tempfile.mkdtemp(prefix="bench-compact-")
    estimators, startup = {}, {}
    for backend, precision in SETTINGS:
        if precision == "bf16" and not bf16_available(backend):
            print(f"{backend} {precision}: skipped (this CPU has no bf16 instructions for it)")
            continue
        t0 = time.perf_counter()
        est = CompactDepthEstimator(CompactDepthEstimator.Params(
            checkpoint=args.model, backend=backend, precision=precision, threads=args.threads,
            cache_dir=cache, warmup_runs=3), Context())
        startup[(backend, precision)] = time.perf_counter() - t0
        estimators[(backend, precision)] = est
    cam = next(iter(estimators.values())).input_camera
    views = [make_view(cam, seed=s, frame_index=s) for s in range(8)]
    times = {k: [] for k in estimators}
    ref = {i: estimators[("torch", "fp32")].estimate(v).depth_m for i, v in enumerate(views)}
    diff = {k: 0.0 for k in estimators}
    rounds = max(1, args.frames // len(views))
    for _ in range(rounds):
        for key, est in estimators.items():
            for i, v in enumerate(views):
                t0 = time.perf_counter()
                d = est.estimate(v).depth_m
                times[key].append(time.perf_counter() - t0)
                diff[key] = max(diff[key], float(np.nanmax(np.abs(d - ref[i]) / ref[i])))
    base = float(np.median(times[("torch", "fp32")]))
    print(f"compact model {estimators[('torch', 'fp32')].model_folder.folder}, input {cam.width}x{cam.height}, "
          f"{rounds * len(views)} frames per setting, load average {os.getloadavg()[0]:.2f}")
    print(f"{'backend':12s} {'prec':5s} {'start s':>8s} {'median ms':>10s} {'p90 ms':>8s} {'frames/s':>9s} {'x torch':>8s} {'max rel diff':>13s}")
    for (backend, precision), t in times.items():
        med, p90 = float(np.median(t)), float(np.percentile(t, 90))
        print(f"{backend:12s} {precision:5s} {startup[(backend, precision)]:8.2f} {med * 1e3:10.2f} {p90 * 1e3:8.2f} "
              f"{1 / med:9.1f} {base / med:8.2f} {diff[(backend, precision)]:13.2e}")
    print("(start s: in this process, after the others' imports, cold cache; int8 is static post-training quantisation)")
    if args.startup:
        import sys
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_depth import print_startup, run_probe

        print(f"start-up, each a fresh process (cold: empty cache, the export child runs; warm: the same cache), "
              f"load average {os.getloadavg()[0]:.2f}")
        for backend, precision in estimators:
            spec = {"type": "compact", "params": {"checkpoint": args.model, "backend": backend, "precision": precision,
                                                  "threads": args.threads, "warmup_runs": 1,
                                                  "cache_dir": tempfile.mkdtemp(prefix="bench-compact-start-")}}
            cold = run_probe(spec)
            print_startup(f"compact {backend} {precision}", cold, run_probe(spec) if "error" not in cold else cold)


if __name__ == "__main__":
    main()
