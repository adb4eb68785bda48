"""ROS bag reading in bounded memory: peak resident memory against the number of frames.

    python bench/bench_rosbag.py [--frames 250,1000,4000] [--size 160x120] [--storage mcap|sqlite3]

For each frame count a bag of rgb8 camera frames (with CameraInfo and odometry at the frame
times) is written to a temporary folder with ``rosbags``; a fresh Python process then indexes it
with ``read_rosbag`` and plays it as the ``dataset`` vehicle does (every frame's image loaded
once, in order). Printed per bag: its size, index and playback times, and the peak resident
memory above the process's memory before reading (``getrusage`` ru_maxrss), with the ratio to
the smallest bag's. The baseline is what an eager reader would have to hold: all decoded frames
(frame count x bytes per frame). Bounded memory shows as a peak ratio near 1 while the bag and
frame count ratios grow.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_bag(path: Path, frames: int, width: int, height: int, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        image_c = w.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=store)
        info_c = w.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store)
        odom_c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)

        def header(ns, frame):
            return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

        roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        K = np.array([width * 0.8, 0, width / 2 - 0.5, 0, width * 0.8, height / 2 - 0.5, 0, 0, 1], dtype=np.float64)
        P = np.zeros(12)
        info = t["sensor_msgs/msg/CameraInfo"](header=header(10**9, "camera_optical_frame"), height=height, width=width,
                                               distortion_model="plumb_bob", d=np.zeros(5), k=K, r=np.eye(3).reshape(-1),
                                               p=P, binning_x=0, binning_y=0, roi=roi)
        w.write(info_c, 10**9, store.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
        V3, Q = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        cov = np.zeros(36)
        for i in range(frames):
            ns = 10**9 + i * 100_000_000  # 10 Hz
            image = np.roll(base, i, axis=1)
            msg = t["sensor_msgs/msg/Image"](header=header(ns, "camera_optical_frame"), height=height, width=width,
                                             encoding="rgb8", is_bigendian=0, step=3 * width, data=image.reshape(-1))
            w.write(image_c, ns, store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
            pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=0.05 * i, y=0.0, z=1.0),
                                               orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0))
            odom = t["nav_msgs/msg/Odometry"](
                header=header(ns, "odom"), child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
                    covariance=cov))
            w.write(odom_c, ns, store.serialize_cdr(odom, "nav_msgs/msg/Odometry"))


def child(bag: str) -> None:
    """Index and play one bag; print its figures as JSON (a fresh process per bag)."""
    import gc

    import rosbags.highlevel  # noqa: F401  (libraries imported first: the growth is the reading's own)
    import scipy.spatial.transform  # noqa: F401

    from mononav_core.datasets.rosbag import read_rosbag

    gc.collect()
    before_kb = _rss_kb()
    t0 = time.perf_counter()
    rec = read_rosbag(bag)
    t_index = time.perf_counter() - t0
    t0 = time.perf_counter()
    checksum = 0
    for frame in rec:
        checksum += int(frame.load_image()[0, 0, 0])
    t_play = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"frames": len(rec), "index_s": t_index, "play_s": t_play, "before_kb": before_kb,
                      "peak_kb": peak_kb, "checksum": checksum}))


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", default="250,1000,4000", help="comma-separated frame counts")
    parser.add_argument("--size", default="160x120", help="image WIDTHxHEIGHT")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    width, height = (int(v) for v in args.size.split("x"))
    counts = [int(v) for v in args.frames.split(",")]
    frame_mb = width * height * 3 / 2**20
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            bag = Path(tmp) / f"bag{n}"
            t0 = time.perf_counter()
            write_bag(bag, n, width, height, args.storage)
            t_write = time.perf_counter() - t0
            size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 2**20
            out = subprocess.run([sys.executable, __file__, "--child", str(bag)], capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            assert r["frames"] == n, r
            r.update(n=n, size_mb=size_mb, write_s=t_write, growth_mb=(r["peak_kb"] - r["before_kb"]) / 1024)
            rows.append(r)
    first = rows[0]
    print(f"storage {args.storage}, {width}x{height} rgb8 frames ({frame_mb:.3f} MB decoded each), fresh process per bag")
    print(f"{'frames':>7} {'bag MB':>8} {'eager MB':>9} {'index s':>8} {'play ms/fr':>10} {'peak-base MB':>13} "
          f"{'peak ratio':>10} {'frames ratio':>12}")
    for r in rows:
        print(f"{r['n']:>7} {r['size_mb']:>8.1f} {r['n'] * frame_mb:>9.1f} {r['index_s']:>8.2f} "
              f"{1e3 * r['play_s'] / r['n']:>10.2f} {r['growth_mb']:>13.1f} {r['growth_mb'] / first['growth_mb']:>10.2f} "
              f"{r['n'] / first['n']:>12.1f}")


if __name__ == "__main__":
    main()
