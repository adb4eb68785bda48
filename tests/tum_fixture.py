"""A generated TUM RGB-D recording (colour, depth and ground truth at unaligned times) for tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from mononav_core.camera import PinholeCamera, save_intrinsics_json
from mononav_core.geometry import make_transform

T0 = 1305031102.175304  # a TUM-like absolute time
RGB_PERIOD = 1 / 30
GT_PERIOD = 0.01
H, W = 24, 32
SMALL = PinholeCamera(W, H, 26.0, 26.0, 15.5, 11.5)


def true_pose_tum(t):
    """A smooth camera trajectory in the mocap world (arbitrary frame: here z is not up)."""
    s = t - T0
    R = Rotation.from_euler("xyz", [0.3 + 0.2 * s, -0.1 * s, 0.5 * s]).as_matrix()
    return make_transform(R, [1.0 + 0.4 * s, -0.2 * s, 1.5 + 0.1 * s * s])


def depth_value(i):
    return 0.5 + 0.25 * i


def write_tum(folder: Path, n=6, depth_offset_s=0.011, gt_offset_s=0.0037, extra_lines="", intrinsics=True):
    (folder / "rgb").mkdir(parents=True)
    if intrinsics:
        save_intrinsics_json(SMALL, folder / "intrinsics.json")
    (folder / "depth").mkdir()
    rgb = ["# color images", "# timestamp filename"]
    depth = ["# depth maps", "# timestamp filename"]
    for i in range(n):
        t = T0 + i * RGB_PERIOD
        name = f"rgb/{t:.6f}.png"
        cv2.imwrite(str(folder / name), np.full((H, W, 3), (10 * i, 20, 200), np.uint8))  # BGR on disk
        rgb.append(f"{t:.6f} {name}")
        td = t + depth_offset_s  # depth not captured at the same instant
        dname = f"depth/{td:.6f}.png"
        d = np.full((H, W), round(depth_value(i) * 5000), np.uint16)
        d[0, 0] = 0
        cv2.imwrite(str(folder / dname), d)
        depth.append(f"{td:.6f} {dname}")
    gt = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    t = T0 - 0.05 + gt_offset_s
    while t < T0 + n * RGB_PERIOD + 0.05:
        T = true_pose_tum(t)
        q = Rotation.from_matrix(T[:3, :3]).as_quat()  # x y z w
        gt.append(f"{t:.4f} " + " ".join(f"{v:.6f}" for v in [*T[:3, 3], *q]))
        t += GT_PERIOD
    (folder / "rgb.txt").write_text("\n".join(rgb) + "\n" + extra_lines)
    (folder / "depth.txt").write_text("\n".join(depth) + "\n")
    (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")
