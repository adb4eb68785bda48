"""Simulator speed: simulated seconds per wall-clock second for the default `sim` config.

Drives SimVehicle the way the navigation loop does (observe, then apply one setpoint) with the
default parameters (t-intersection world, Wolfwhoop 640x480 fish-eye at 4 Hz, 0.12 s latency,
drifting odometry), and per delivered frame one ground-truth depth render of a 640x480 Kinect
view (what the oracle depth estimator asks for). Prints the real-time factor and where the
time goes, plus a baseline measured in this process: a bare Open3D cast_rays of the same
640x480 rays at each frame's pose, timed during the flight but left out of its wall time (and,
as before, 10 such casts after it), so render figures can be read independently of the
machine's load. The bounds ("if only the bare ray casts were paid") price each 640x480 cast at
that baseline: the bound of the casts the simulator really makes (its renderer's ray count; the
ground truth is rendered from block corners, vehicle.ground_truth_block_px, 4 here, so it casts
far fewer rays than its pixels) is the one the goal (>= 0.8) is measured against; the nominal
bound (ray-cast camera pixels plus one full cast per oracle view, the only one reported before)
and the bound of a full-resolution render (every camera and oracle pixel) are printed beside it.

    python bench/bench_sim.py [--sim-seconds 20] [--setpoint-s 0.1] [--no-oracle]
    python bench/bench_sim.py --ground-truth-block-px 1    # cast every ground-truth pixel (before)
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=20.0, help="simulated flight time (default 20 s)")
    ap.add_argument("--setpoint-s", type=float, default=0.1, help="duration of each setpoint (default 0.1 s)")
    ap.add_argument("--no-oracle", action="store_true", help="skip the per-frame Kinect ground-truth render")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--full-res", action="store_true", help="ray-cast every camera pixel (camera.render_scale: 1)")
    ap.add_argument("--ground-truth-block-px", type=int, default=None,
                    help="vehicle.ground_truth_block_px (1: cast every ground-truth pixel; default: the sim's default)")
    args = ap.parse_args()

    from mononav_core.camera import KINECT
    from mononav_core.interfaces import Context
    from mononav_core.types import Setpoint
    from mononav_vehicles.sim import SimVehicle
    from mononav_vehicles.sim.rays import origin_and_directions

    t_build = time.perf_counter()
    overrides = {"camera": {"render_scale": 1.0}} if args.full_res else {}
    if args.ground_truth_block_px is not None:
        overrides["ground_truth_block_px"] = args.ground_truth_block_px
    params = SimVehicle.Params.model_validate(overrides)
    vehicle = SimVehicle(params, Context(seed=args.seed))
    build_s = time.perf_counter() - t_build
    cam = vehicle.camera
    # Warm the per-camera ray caches (done once per run, not per frame), then time the flight.
    t_warm = time.perf_counter()
    vehicle.renderer.rays_of(vehicle._render_camera)
    vehicle.renderer.rays_of(KINECT)
    warm_s = time.perf_counter() - t_warm
    vehicle.start()
    vehicle.observe()
    for key in list(vehicle.timing_s):
        vehicle.timing_s[key] = 0.0
    for key in list(vehicle.renderer.timing_s):
        vehicle.renderer.timing_s[key] = 0.0
    frames0 = vehicle.frames_rendered
    rays0 = vehicle.renderer.rays_cast

    o3d = vehicle.scene._o3d
    rays_c = vehicle.renderer.rays_of(KINECT)

    def bare_rays(T_world_camera):
        # The simulator's own ray builder: a threaded OpenBLAS product here would leave its
        # threads spinning through the timed cast and inflate the baseline (sim/rays.py).
        T = np.asarray(T_world_camera, dtype=np.float32)
        return o3d.core.Tensor(origin_and_directions(T[:3, :3], T[:3, 3], rays_c)[0])

    sim0 = vehicle.clock_s()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    oracle_s, loop_s, steps, frames = 0.0, 0.0, 0, 0
    # The baseline interleaved with the flight: one bare cast of every Kinect pixel at each
    # frame's pose, so the bound sees the same poses and the same machine load as the flight
    # (left out of the flight's wall and CPU time).
    bare_s, bare_cpu_s, skip_wall_s, skip_cpu_s = 0.0, 0.0, 0.0, 0.0
    while vehicle.clock_s() - sim0 < args.sim_seconds - 1e-9:
        t = vehicle.clock_s() - sim0
        t0 = time.perf_counter()
        obs = vehicle.observe()
        if obs.frame is not None:
            frames += 1
            if not args.no_oracle:
                t1 = time.perf_counter()
                obs.ground_truth.render_depth(KINECT, obs.ground_truth.T_world_camera)
                oracle_s += time.perf_counter() - t1
            tb0, cb0 = time.perf_counter(), time.process_time()
            tensor = bare_rays(obs.ground_truth.T_world_camera)
            tb1, cb1 = time.perf_counter(), time.process_time()
            vehicle.scene._scene.cast_rays(tensor)
            tb2, cb2 = time.perf_counter(), time.process_time()
            bare_s += tb2 - tb1
            bare_cpu_s += cb2 - cb1  # the cast alone (building the rays is the simulator's overhead)
            skip_wall_s += tb2 - tb0
            skip_cpu_s += cb2 - cb0
        # A gentle weave down the main corridor (yaw +-0.19 rad, +-0.12 m sideways), slowing
        # before the crossing corridor's far wall.
        speed = 0.5 if t < 14.0 else 0.15
        events = vehicle.apply(Setpoint(speed, 0.0, 0.15 * math.cos(0.8 * t), 0.4, args.setpoint_s))
        steps += 1
        loop_s += time.perf_counter() - t0
        if obs.frame is not None:
            loop_s -= tb2 - tb0
        if events.collision:
            print(f"note: collision at t={vehicle.clock_s():.2f} s ({events.message}); the timing covers the flight so far")
            break
    wall = time.perf_counter() - wall0 - skip_wall_s
    cpu = time.process_time() - cpu0 - skip_cpu_s
    sim = vehicle.clock_s() - sim0
    rays_per_frame = (vehicle.renderer.rays_cast - rays0) / max(frames, 1)

    # The earlier baseline, after the flight: 10 bare casts of the Kinect rays at the last pose.
    tensor = bare_rays(obs.ground_truth.T_world_camera)
    vehicle.scene._scene.cast_rays(tensor)
    n_base = 10
    tb = time.perf_counter()
    for _ in range(n_base):
        vehicle.scene._scene.cast_rays(tensor)
    bare_ms = (time.perf_counter() - tb) / n_base * 1000

    timing = dict(vehicle.timing_s)
    rt = dict(vehicle.renderer.timing_s)
    rendered = vehicle.frames_rendered - frames0
    accounted = sum(timing.values())
    rc = vehicle._render_camera
    print(f"simulator benchmark: {'full-resolution' if args.full_res else 'default'} sim config ({vehicle.world.name}, "
          f"{cam.width}x{cam.height} {cam.model} camera ray-cast at {rc.width}x{rc.height}, "
          f"{vehicle.params.camera.frame_rate_hz:g} Hz, physics {vehicle.params.physics_step_s * 1000:g} ms), "
          f"oracle Kinect 640x480 view per frame: {'no' if args.no_oracle else 'yes'}, "
          f"ground truth from {vehicle.params.resolved_ground_truth_block_px()} px blocks")
    try:
        load = os.getloadavg()
        print(f"machine: {os.cpu_count()} cpus, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (shared machines slow everything down)")
    except OSError:
        pass
    print(f"setup: build {build_s:.2f} s, ray tables {warm_s:.2f} s (once per camera)")
    print(f"flight: {sim:.2f} s simulated in {wall:.2f} s wall ({cpu:.2f} s CPU), {steps} setpoints, {frames} frames")
    print(f"REAL-TIME FACTOR: {sim / wall:.2f}x (simulated s per wall s; goal >= 3x)")
    print(f"  per CPU-second: {sim / max(cpu, 1e-9):.2f} simulated s")
    print("where the wall time goes:")
    rows = [
        ("render RGB frames (ray cast + shade)", timing.get("render", 0.0)),
        ("  of which ray casting", rt.get("raycast", 0.0) - timing.get("render_depth", 0.0)),
        ("  of which texturing/shading", rt.get("shade", 0.0)),
        ("analog artifacts", timing.get("artifacts", 0.0)),
        ("oracle depth renders (Kinect view)", timing.get("render_depth", 0.0)),
        ("physics (dynamics integration)", timing.get("physics", 0.0)),
        ("collision + clearance queries", timing.get("collision", 0.0)),
        ("odometry + frame schedule", timing.get("odometry_and_schedule", 0.0)),
        ("other (observe/apply overhead)", loop_s - accounted),
    ]
    for name, s in rows:
        print(f"  {name:<40s} {s:7.2f} s  {100 * s / max(wall, 1e-9):5.1f} %")
    if rendered:
        per_frame = timing.get("render", 0.0) / rendered * 1000
        print(f"per frame: RGB render {per_frame:.1f} ms, oracle depth "
              f"{timing.get('render_depth', 0.0) / max(frames, 1) * 1000:.1f} ms")
        interleaved_ms = bare_s / max(frames, 1) * 1000
        print(f"baseline (same process): bare Open3D cast_rays of {rays_c.shape[1]} rays = {interleaved_ms:.1f} ms "
              f"(one per frame, at its pose, during the flight); {bare_ms:.1f} ms after it (10 at the last pose); "
              f"an RGB frame costs {per_frame / interleaved_ms:.2f}x the first")
        # Three bounds, each "the real-time factor if only bare casts of 640x480 rays were paid":
        # for the casts the simulator really makes (the renderer's ray count: the ray-cast camera
        # at its render scale plus the ground truth from block corners), for the nominal count
        # (the ray-cast camera's pixels plus one per oracle view: what this script reported before
        # as its only bound, though the block-corner ground truth casts far fewer rays), and for a
        # full-resolution render (every camera pixel plus every oracle pixel).
        actual = rays_per_frame / (640 * 480)
        casts = (rc.width * rc.height) / (640 * 480) + (0 if args.no_oracle else 1)
        full = (cam.width * cam.height) / (640 * 480) + (0 if args.no_oracle else 1)
        bound_actual = sim / (frames * actual * interleaved_ms / 1000)
        bound = sim / (frames * casts * interleaved_ms / 1000)
        bound_full = sim / (frames * full * interleaved_ms / 1000)
        bound_actual_after = sim / (frames * actual * bare_ms / 1000)
        print(f"rays actually cast per frame: {rays_per_frame:.0f} ({actual:.2f} x 640x480)")
        print(f"bare-cast bounds (real-time factor if only bare casts of 640x480 rays were paid, interleaved baseline):"
              f" the casts made ({actual:.2f} per frame) {bound_actual:.2f}x; nominal ({casts:.2f} per frame: ray-cast"
              f" camera + one per oracle view) {bound:.2f}x; full-resolution render ({full:.2f} per frame) {bound_full:.2f}x")
        print(f"REAL-TIME FACTOR / BOUND OF THE CASTS MADE: {sim / wall / bound_actual:.2f} (goal >= 0.8; "
              f"{sim / wall / bound_actual_after:.2f} with the baseline after the flight)")
        print(f"real-time factor / nominal bound {sim / wall / bound:.2f}; / full-resolution bound {sim / wall / bound_full:.2f}")
        # The same ratio in CPU time (the flight's CPU against the bare casts' CPU): steadier on a
        # loaded machine, where wall time waits for other processes.
        bare_cpu_per_frame = bare_cpu_s / max(frames, 1)
        print(f"in CPU time: {sim / max(cpu, 1e-9):.2f} simulated s per CPU s; bound of the casts made"
              f" {sim / (frames * actual * bare_cpu_per_frame):.2f}; ratio {frames * actual * bare_cpu_per_frame / max(cpu, 1e-9):.2f}")
    vehicle.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
