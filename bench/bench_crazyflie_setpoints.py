"""Setpoint stream of the Crazyflie vehicle under a slow pipeline, over the fake CRTP radio.

Prints the gaps between hover setpoints the (fake) firmware received while the navigation
side spends ``--depth-s`` per frame, for the vehicle's streaming thread and for a baseline
that sends one setpoint per pipeline iteration from the loop thread (the original
mononav_cf.py's pattern), measured in the same process. Also the key-to-motors-off latency of
an emergency stop ('q'). The firmware's commander watchdog levels the vehicle after 0.5 s
without setpoints.

    python bench/bench_crazyflie_setpoints.py [--depth-s 0.3] [--seconds 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parents[1] / "plugins" / "vehicles" / "tests"


def _support():
    spec = importlib.util.spec_from_file_location("crazyflie_test_support", TESTS / "crazyflie_test_support.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["crazyflie_test_support"] = module
    spec.loader.exec_module(module)
    return module


def gap_stats(firmware, t0, t1):
    t = np.array([r.time_s for r in firmware.packets("hover") if t0 <= r.time_s <= t1])
    g = np.diff(t)
    return len(t) / (t1 - t0), float(np.median(g)), float(np.percentile(g, 99)), float(g.max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--depth-s", type=float, default=0.3)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    import warnings

    warnings.simplefilter("ignore")
    support = _support()
    from mononav_core.types import Setpoint

    tmp = Path(tempfile.mkdtemp())
    sp = Setpoint(0.3, 0.0, 0.2, 0.5, 0.1)

    # The vehicle: apply() hands over, the streaming thread keeps sending.
    fw = support.fake.FakeFirmware(name="bench-vehicle")
    support.fake.register(fw)
    vehicle = support.build_vehicle(tmp, fw.uri, setpoint_rate_hz=20.0)
    vehicle.start()
    t0 = time.monotonic()
    while time.monotonic() - t0 < args.seconds:
        vehicle.observe()
        time.sleep(args.depth_s)  # depth estimate
        vehicle.apply(sp)
    t1 = time.monotonic()
    ours = gap_stats(fw, t0, t1)
    # Emergency stop latency: key callback -> stop packet decoded by the firmware.
    t_key = time.monotonic()
    vehicle._on_key("q")
    stop_latency_ms = (fw.packets("stop")[0].time_s - t_key) * 1e3
    vehicle.close()
    support.fake.unregister(fw)

    # Baseline: one setpoint per pipeline iteration, sent from the loop thread.
    fw = support.fake.FakeFirmware(name="bench-baseline")
    support.fake.register(fw)
    from mononav_vehicles.crazyflie.link import CrazyflieLink

    link = CrazyflieLink(fw.uri, time.monotonic)
    link.connect(5.0)
    t0 = time.monotonic()
    while time.monotonic() - t0 < args.seconds:
        link.commander.send_hover_setpoint(0.3, 0.0, 0.2, 0.5)
        time.sleep(args.depth_s + sp.duration_s)
    t1 = time.monotonic()
    base = gap_stats(fw, t0, t1)
    link.close()
    support.fake.unregister(fw)

    print(f"pipeline time per frame: {args.depth_s:.2f} s, {args.seconds:.1f} s of flight")
    print(f"{'':28s} {'rate Hz':>8s} {'median gap s':>13s} {'p99 gap s':>10s} {'max gap s':>10s}")
    for name, s in (("vehicle (streaming thread)", ours), ("baseline (send per frame)", base)):
        print(f"{name:28s} {s[0]:8.1f} {s[1]:13.3f} {s[2]:10.3f} {s[3]:10.3f}")
    print(f"max-gap ratio baseline/vehicle: {base[3] / ours[3]:.1f}x")
    print(f"emergency stop: key -> stop packet at the firmware: {stop_latency_ms:.1f} ms")


if __name__ == "__main__":
    main()
