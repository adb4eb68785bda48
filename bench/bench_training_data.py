"""Frames per second of `mononav record-training-data` at the compact model's 160x120 view camera.

    python bench/bench_training_data.py [--worlds 3] [--frames 40] [--view kinect]

Records ``--worlds`` randomised worlds (configs/training-data.yaml, artifacts on) into a temporary
folder with one process, and prints the generator's frames/s beside the baseline measured in
the same process: rendering the raw camera frame alone (the simulator's own cost per frame),
so the ratio says what retargeting, the ground-truth depth and the writing add.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5}


def main() -> int:
    import numpy as np

    from mononav_core.cli import _registry
    from mononav_core.config import load_config
    from mononav_core.interfaces import Context
    from mononav_vehicles.sim import SimVehicle
    from mononav_vehicles.training_data import WorldJob, parse_view_camera, record_world, sample_poses, world_params

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--view", default=None, help="view camera spec (default: 160x120 scaled Kinect)")
    args = ap.parse_args()
    import json

    view = parse_view_camera(args.view or json.dumps(SMALL))
    config = load_config(ROOT / "configs" / "training-data.yaml", _registry())
    sim_params = config.components["vehicle"].params
    families = ["straight-hallway", "t-intersection", "open-hall-columns", "curved-hallway", "dead-end"]
    jobs = [WorldJob(families[i % len(families)], i, True) for i in range(args.worlds)]

    # Interleaved per world (the machine is shared: both see the same load): the baseline renders
    # the raw frames alone at that world's poses, then the generator records the world.
    base_s = gen_s = 0.0
    base_frames = 0
    with tempfile.TemporaryDirectory() as tmp:
        for job in jobs:
            sim = SimVehicle(world_params(sim_params, job), Context(seed=job.seed))
            poses = sample_poses(sim.scene, args.frames, np.random.default_rng(job.seed))
            t0 = time.perf_counter()
            for i, T in enumerate(poses):
                sim.render_frame(T @ sim.T_body_camera, i)
            base_s += time.perf_counter() - t0
            base_frames += len(poses)
            t0 = time.perf_counter()
            record_world(sim_params, job, Path(tmp), args.frames, view)
            gen_s += time.perf_counter() - t0
    gen_fps = args.worlds * args.frames / gen_s
    base_fps = base_frames / base_s
    print(f"view camera {view.width}x{view.height}, {args.worlds} worlds x {args.frames} frames, 1 process")
    print(f"record-training-data: {gen_fps:.1f} frames/s (world setup, poses, render, retarget, depth, JPEG/npy writes)")
    print(f"baseline raw frame render only: {base_fps:.1f} frames/s; generator / baseline = {gen_fps / base_fps:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
