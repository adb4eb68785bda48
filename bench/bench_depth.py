"""Per-frame cost of retargeting and of each depth estimator on the CPU.

    OMP_NUM_THREADS=1 python bench/bench_depth.py [--repeats N]

Retargeting (goal: < 3 ms per 640x480 frame) is compared with the per-frame cv2.undistort +
resize the original pipeline ran, measured here in the same process. Estimators run with the
tiny random checkpoints of the tests (the real checkpoints are timed too when they are in the
local Hugging Face cache; nothing is downloaded).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

from mononav_core.camera import KINECT
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.retarget import Retargeter
from mononav_core.testing.depth import hallway_depth, make_view


def per_call_ms(fn, repeats: int) -> float:
    fn()  # warm caches
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def bench_retarget(repeats: int) -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=(480, 640, 3), dtype=np.uint8)
    cam = WOLFWHOOP_WT05
    K_new = KINECT.K

    def original():
        # the original: undistort to a new camera matrix every frame, then resize
        undistorted = cv2.undistort(image, cam.K, cam.distortion, None, K_new)
        return cv2.resize(undistorted, (640, 480))

    baseline = per_call_ms(original, repeats)
    print(f"retarget 640x480 -> Kinect 640x480 (baseline cv2.undistort per frame: {baseline:.2f} ms)")
    for yaws in [(0.0,), (30.0, 0.0, -30.0)]:
        t0 = time.perf_counter()
        r = Retargeter(cam, KINECT, yaws)
        build_ms = (time.perf_counter() - t0) * 1e3
        from mononav_core.types import Frame

        frame = Frame(image, cam, 0.0, np.eye(4))
        ms = per_call_ms(lambda: r.views(frame), repeats)
        per_view = ms / len(yaws)
        print(f"  {len(yaws)} view(s): {ms:.2f} ms/frame ({per_view:.2f} ms/view, goal < 3 ms/view), "
              f"{baseline / per_view:.1f}x faster per view than the baseline; tables built once in {build_ms:.0f} ms")


def bench_oracle(repeats: int) -> None:
    from mononav_depth.oracle import OracleDepth

    view = make_view(KINECT, with_ground_truth=True)
    for noise in ("none", "zoedepth"):
        est = OracleDepth(OracleDepth.Params(noise=noise), Context(seed=1))
        print(f"oracle noise={noise}: {per_call_ms(lambda: est.estimate(view), repeats):.2f} ms/view (640x480)")


def bench_learned(repeats: int) -> None:
    try:
        import torch
    except ImportError:
        print("torch not installed: learned estimators skipped")
        return
    from mononav_depth.depth_anything import DepthAnythingEstimator
    from mononav_depth.tiny_models import save_tiny_depth_anything, save_tiny_zoedepth
    from mononav_depth.zoedepth import ZoeDepthEstimator

    print(f"torch threads: {torch.get_num_threads()}")
    view = make_view(KINECT)
    with tempfile.TemporaryDirectory() as tmp:
        for cls, save, extra in [
            (ZoeDepthEstimator, save_tiny_zoedepth, {"flip_augmentation": False}),
            (ZoeDepthEstimator, save_tiny_zoedepth, {"flip_augmentation": True}),
            (DepthAnythingEstimator, save_tiny_depth_anything, {}),
        ]:
            folder = save(Path(tmp) / f"{cls.__name__}-{len(extra)}")
            t0 = time.perf_counter()
            est = cls(cls.Params(checkpoint=str(folder), device="cpu", warmup_runs=2, **extra), Context())
            load_s = time.perf_counter() - t0
            ms = per_call_ms(lambda: est.estimate(view), repeats)
            print(f"{cls.name} tiny {extra or ''}: {ms:.1f} ms/view on CPU (load + 2 warm-ups {load_s:.1f} s)")
        for cls in (ZoeDepthEstimator, DepthAnythingEstimator):
            hub_id = cls.Params.model_fields["checkpoint"].default
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    import os

                    os.environ["HF_HUB_OFFLINE"] = "1"
                    est = cls(cls.Params(device="cpu", warmup_runs=1), Context())
            except Exception as exc:
                print(f"{cls.name} {hub_id}: not timed ({str(exc)[:90]}...)")
                continue
            ms = per_call_ms(lambda: est.estimate(view), max(1, repeats // 10))
            print(f"{cls.name} {hub_id}: {ms:.0f} ms/view on CPU")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    bench_retarget(args.repeats)
    bench_oracle(max(3, args.repeats // 3))
    bench_learned(max(3, args.repeats // 6))


if __name__ == "__main__":
    main()
