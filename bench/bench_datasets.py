"""Dataset I/O speed: our MonoNav reader/writer against plain OpenCV/numpy calls (same process).

    python bench/bench_datasets.py [FOLDER]

FOLDER defaults to ../shared/datasets/mononav-demo-hallway (read only). Prints per-frame
milliseconds and the ratio to the baseline (the bare cv2.imread + np.loadtxt a hand-written
script would do), so the checks and conversions the reader adds are visible.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from mononav_core.datasets.mononav import MonoNavWriter, read_mononav


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(folder: Path) -> None:
    rec = read_mononav(folder)
    n = len(rec)
    poses = sorted((folder / "crazyflie-poses").glob("*.pose.txt"))
    images = sorted((folder / "crazyflie-rgb-images").glob("*.rgb.jpg"))

    t_index = best_of(lambda: read_mononav(folder))
    t_index_base = best_of(lambda: [np.loadtxt(p) for p in poses])
    print(f"index + poses: {1e3 * t_index / n:.3f} ms/frame, baseline np.loadtxt {1e3 * t_index_base / n:.3f} "
          f"(ratio {t_index / t_index_base:.2f})")

    t_lenient = best_of(lambda: read_mononav(folder, lenient=True), repeats=1)
    print(f"lenient read (decode check): {1e3 * t_lenient / n:.3f} ms/frame")

    t_load = best_of(lambda: [f.load_image() for f in rec])
    t_load_base = best_of(lambda: [cv2.imread(str(p)) for p in images])
    print(f"image load (RGB): {1e3 * t_load / n:.2f} ms/frame, baseline cv2.imread (BGR) {1e3 * t_load_base / n:.2f} "
          f"(ratio {t_load / t_load_base:.2f})")

    frames = [(f.index, f.load_image(), f.T_world_camera) for f in rec[:20]]
    with tempfile.TemporaryDirectory() as tmp:
        writer = MonoNavWriter(Path(tmp) / "w")
        t_write = best_of(lambda: [writer.write_frame(i, im, T) for i, im, T in frames], repeats=3)
        t_write_base = best_of(lambda: [(cv2.imwrite(f"{tmp}/{i}.jpg", im[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95]),
                                         np.savetxt(f"{tmp}/{i}.txt", T)) for i, im, T in frames], repeats=3)
    print(f"write frame: {1e3 * t_write / len(frames):.2f} ms/frame, baseline {1e3 * t_write_base / len(frames):.2f} "
          f"(ratio {t_write / t_write_base:.2f})")


if __name__ == "__main__":
    default = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "mononav-demo-hallway"
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    if not target.is_dir():
        sys.exit(f"{target}: not found; pass a MonoNav dataset folder")
    main(target)
