"""A generated recording in the MonoNav dataset layout (raw frames, poses, kinect depth) for tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_core.camera import PinholeCamera
from mononav_core.datasets.mononav import MonoNavWriter
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import pose_2d

SMALL = PinholeCamera(64, 48, 40.0, 40.0, 31.5, 23.5)


def _poses(n):
    return [pose_2d(0.3 * i, 0.05 * i, 1.0, 0.1 * i) @ T_BODY_CAMERA_FORWARD for i in range(n)]


def _smooth_image(rng, shape=(48, 64)):
    # Smooth content survives JPEG nearly unchanged, so the comparison can be tight.
    base = rng.integers(0, 255, (6, 8, 3)).astype(np.uint8)
    import cv2

    return cv2.resize(base, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def write_sample(folder: Path, n=4, camera=SMALL, kinect=True, timestamps=True):
    rng = np.random.default_rng(1)
    writer = MonoNavWriter(folder)
    writer.write_intrinsics(camera)
    images, depths = [], []
    for i, T in enumerate(_poses(n)):
        image = _smooth_image(rng, camera.shape)
        writer.write_frame(i, image, T, timestamp_s=0.25 * i if timestamps else None)
        images.append(image)
        if kinect:
            depth = rng.uniform(0.5, 4.0, camera.shape).astype(np.float32)
            depth[0, :5] = np.nan
            writer.write_kinect(i, image, depth, camera=camera)
            depths.append(depth)
    return images, depths
