"""Small learnable recordings for the compact-depth tests (MonoNav layout, depth in a small camera).

Each frame is a "corridor" seen from a random height: depth grows towards the image centre row
and the image is shaded by depth (near = bright), with a random texture on top, so a network can
learn depth from the image within a few steps and the loss must fall.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_core.camera import PinholeCamera
from mononav_core.datasets.mononav import MonoNavWriter
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import pose_2d

CAMERA = PinholeCamera(48, 32, 30.0, 30.0, 23.5, 15.5)
TRAIN_CONFIG = """
data:
  recordings: [{data}]
  val_fraction: 0.34
model:
  input_camera: {{width: 48, height: 32, fx: 30.0, fy: 30.0, cx: 23.5, cy: 15.5, model: pinhole}}
  encoder_channels: [8, 8, 16, 16, 16]
  decoder_channels: [16, 16, 8, 8, 8]
train:
  epochs: 3
  batch_size: 4
  lr: 0.01
  seed: 3
  threads: 1
  checkpoint_every_steps: 2
  log_every_steps: 1
output:
  dir: {out}
  name: test-compact
"""


def pair(rng: np.random.Generator, camera: PinholeCamera = CAMERA) -> tuple[np.ndarray, np.ndarray]:
    h, w = camera.shape
    v = (np.arange(h, dtype=np.float32) - camera.cy)[:, None] / camera.fy
    u = (np.arange(w, dtype=np.float32) - camera.cx)[None, :] / camera.fx
    height = rng.uniform(0.4, 1.2)
    half_width = rng.uniform(0.8, 1.5)
    with np.errstate(divide="ignore"):
        floor = np.where(v > 1e-3, height / np.maximum(v, 1e-3), np.inf)
        ceiling = np.where(v < -1e-3, (2.5 - height) / np.maximum(-v, 1e-3), np.inf)
        walls = half_width / np.maximum(np.abs(u), 1e-3)
    depth = np.minimum(np.minimum(floor, ceiling), np.minimum(walls, 8.0)).astype(np.float32)
    shade = np.clip(255 * (1.2 - np.log(depth) / np.log(8.0)), 0, 255)
    image = np.repeat(shade[..., None], 3, axis=2) * rng.uniform(0.8, 1.0, (1, 1, 3))
    image = np.clip(image + rng.normal(0, 6, image.shape), 0, 255).astype(np.uint8)
    return image, depth


def write_recordings(root: Path, seeds=(1, 2, 3), frames: int = 8, camera: PinholeCamera = CAMERA,
                     with_depth: bool = True, step_m: float = 0.2) -> list[Path]:
    """One recording per seed, named ``corridor-seedNNNN`` like record-training-data's; the
    camera moves ``step_m`` between frames 0.1 s apart."""
    folders = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        folder = Path(root) / f"corridor-seed{seed:04d}"
        writer = MonoNavWriter(folder)
        writer.write_intrinsics(camera)
        for i in range(frames):
            image, depth = pair(rng, camera)
            T = pose_2d(step_m * i, 0.0, 1.0, 0.0) @ T_BODY_CAMERA_FORWARD
            writer.write_frame(i, image, T, timestamp_s=0.1 * i)
            if with_depth:
                writer.write_kinect(i, image, depth, camera=camera)
        folders.append(folder)
    return folders


def write_config(path: Path, data: Path, out: Path, append: str = "", **replace) -> Path:
    text = TRAIN_CONFIG.format(data=data, out=out) + append
    for old, new in replace.items():
        text = text.replace(old, new)
    path.write_text(text)
    return path
