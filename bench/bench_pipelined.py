"""Pipelined depth (run.pipelined_depth) on vs off: whole episodes on the fake-CRTP Crazyflie.

    python bench/bench_pipelined.py [--depth-s 0.4] [--seconds 4] [--repeats 2]

Flies `mononav run`'s loop (execute_run) on the Crazyflie vehicle over the fake radio of its
tests, with a depth plugin that takes ``--depth-s`` per frame (a CPU depth network), the
primitives planner at 20 setpoints/s and the occupancy map, alternating on / off in this
process. Per mode it prints (medians over the repeats):

- loop setpoints/s: setpoints the loop handed to the commander per second of the loop's flight
  (summary flight_time_s; fusions/s and replans/s likewise);
- fresh packets/s: hover packets the fake firmware received while a loop setpoint was within
  its own duration (the rest repeat a held setpoint or hover while the loop is busy), per
  second from the second setpoint to the end of the last;
- link packets/s: all hover packets over that span (the vehicle's streaming thread keeps this
  at its rate whatever the loop does: the link never starves, see bench_crazyflie_setpoints.py);
- setpoints per fusion, and the mean capture-to-fusion depth latency (on only);

and the on/off ratios. With pipelining the loop's rate is set by its slowest stage (a setpoint
or a depth estimate), without it by their sum.

Measured 2026-12-20 (2-core machine shared with other agents' jobs, load average in the output):
see docs/perception.md, "Pipelined depth".
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "plugins" / "vehicles" / "tests"


def _support():
    sys.path.insert(0, str(TESTS))
    spec = importlib.util.spec_from_file_location("crazyflie_test_support", TESTS / "crazyflie_test_support.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["crazyflie_test_support"] = module
    spec.loader.exec_module(module)
    return module


def make_registry(depth_s: float, windows: list):
    from mononav_core.interfaces import DepthEstimator
    from mononav_core.plugins import PluginRegistry
    from mononav_core.types import DepthImage
    from mononav_vehicles.crazyflie import CrazyflieVehicle

    class TimedCrazyflie(CrazyflieVehicle):
        def apply(self, setpoint):
            windows.append((time.monotonic(), setpoint.duration_s))  # the firmware stamps packets with monotonic
            return super().apply(setpoint)

    class SlowDepth(DepthEstimator):
        def estimate(self, view, history=()):
            time.sleep(depth_s)
            return DepthImage(np.full(view.camera.shape, 4.0, np.float32), view.camera)

    registry = PluginRegistry()
    registry.register("vehicles", "crazyflie-timed", TimedCrazyflie)
    registry.register("depth", "slow", SlowDepth)
    return registry


def episode(support, mode: str, depth_s: float, seconds: float, tmp: Path, n: int) -> dict:
    from mononav_core.config import resolve_config
    from mononav_core.runner import execute_run

    windows: list = []
    registry = make_registry(depth_s, windows)
    fw = support.fake.FakeFirmware(name=f"bench-{mode}-{n}")
    support.fake.register(fw)
    try:
        data = {
            "vehicle": {"type": "crazyflie-timed", **support.fast_params(tmp, fw.uri, height_m=0.5)},
            "depth": {"type": "slow"},
            "map": {"type": "occupancy"},
            "planner": {"type": "primitives", "height_m": 0.5, "setpoint_rate_hz": 20.0},
            "run": {"goal_m": [20.0, 0.0, 0.5], "warm_start_plans": 1, "max_time_s": seconds,
                    "hover_before_land_s": 0.1, "pipelined_depth": mode},
            "output": {"record_frames": False, "plot": False, "save_map": False},
        }
        config = resolve_config(data, registry, source=f"<bench-{mode}>", config_dir=tmp)
        summary, _ = execute_run(config, registry, output_dir=tmp / f"{mode}-{n}", load_installed_hooks=False)
    finally:
        support.fake.unregister(fw)
    flight = windows[1:]  # from the first setpoint to the last (the first waits for nothing)
    t0, t1 = flight[0][0], flight[-1][0] + flight[-1][1]
    span = t1 - t0
    packets = np.array([r.time_s for r in fw.packets("hover") if t0 <= r.time_s <= t1])
    starts = np.array([w[0] for w in flight])
    ends = starts + np.array([w[1] for w in flight])
    i = np.searchsorted(starts, packets, side="right") - 1
    fresh = int(np.sum((i >= 0) & (packets <= ends[np.clip(i, 0, None)])))
    fused, flight_s = summary["frames"], summary["flight_time_s"]  # counts over the loop's whole flight
    return {
        "loop setpoints/s": summary["steps"] / flight_s,
        "fresh packets/s": fresh / span,
        "link packets/s": len(packets) / span,
        "fusions/s": fused / flight_s,
        "replans/s": summary["replans"] / flight_s,
        "setpoints per fusion": summary["steps"] / max(fused, 1),
        "depth latency ms": summary["timings_ms"].get("depth_latency_ms", float("nan")),
        "outcome": summary["outcome"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--depth-s", type=float, default=0.4)
    ap.add_argument("--seconds", type=float, default=4.0, help="flight time per episode (wall clock)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    support = _support()
    tmp = Path(tempfile.mkdtemp(prefix="bench-pipelined-"))
    print(f"load average before: {os.getloadavg()[0]:.2f}; depth {args.depth_s} s/frame, "
          f"{args.seconds} s episodes, {args.repeats} per mode, alternating")
    results: dict[str, list[dict]] = {"on": [], "off": []}
    for n in range(args.repeats):
        for mode in ("on", "off"):
            r = episode(support, mode, args.depth_s, args.seconds, tmp, n)
            results[mode].append(r)
            print(f"  {mode:>3} #{n}: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                                                    for k, v in r.items()))
    keys = [k for k in results["on"][0] if k != "outcome"]
    med = {m: {k: statistics.median(r[k] for r in rs) for k in keys} for m, rs in results.items()}
    print(f"{'median':<22}{'on':>10}{'off':>10}{'on/off':>10}")
    for k in keys:
        on, off = med["on"][k], med["off"][k]
        print(f"{k:<22}{on:>10.2f}{off:>10.2f}{(on / off if off else float('nan')):>10.2f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
