"""Image/depth pairs for training, read from recordings through the core's dataset readers.

A pair is the colour image and the metric depth of one frame in the network's input camera:
- recordings with depth (MonoNav kinect-rgb/kinect-depth folders, TUM RGB-D, simulator
  recordings from ``mononav record-training-data``) give their own pairs; a depth camera that is
  the input camera at another resolution (same field of view) is resampled, any other camera is
  refused (one line naming the recording and both cameras);
- recordings without depth are labelled by a teacher depth estimator on the raw frame retargeted
  into the input camera (``teacher:`` in the config), so a user can distil a large model into the
  compact one on their own footage.

The split is by group of recordings, never by frame: consecutive frames are near copies, and a
frame split would measure memory, not generalisation. ``split_by: seed`` keeps every recording of
one simulated world seed (``...seedNNNN...`` in the folder name) on the same side.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import cv2
import numpy as np

from mononav_core.camera import PinholeCamera
from mononav_core.datasets import detect_format, read_recording
from mononav_core.errors import InputError
from mononav_core.retarget import Retargeter
from mononav_core.types import View

__all__ = ["PairSet", "find_recordings", "split_recordings", "load_pairs", "same_camera", "describe_camera"]

_SEED = re.compile(r"seed[-_]?(\d+)", re.IGNORECASE)
_CAMERA_TOLERANCE = 1e-3  # px: intrinsics written with a few decimals still match


@dataclass
class PairSet:
    """``images`` (N, H, W, 3) uint8 RGB; ``depths`` (N, H, W) float32 metres, NaN = no label;
    ``source`` (N,) index into ``recordings``."""

    images: np.ndarray
    depths: np.ndarray
    source: np.ndarray
    recordings: list[str]

    def __len__(self) -> int:
        return int(len(self.images))


def describe_camera(camera: PinholeCamera) -> str:
    return f"{camera.width}x{camera.height} fx={camera.fx:g} fy={camera.fy:g} cx={camera.cx:g} cy={camera.cy:g}"


def same_camera(a: PinholeCamera, b: PinholeCamera) -> bool:
    return (a.width, a.height) == (b.width, b.height) and all(
        abs(x - y) <= _CAMERA_TOLERANCE for x, y in ((a.fx, b.fx), (a.fy, b.fy), (a.cx, b.cx), (a.cy, b.cy))
    )


def _is_recording(folder: Path) -> bool:
    try:
        detect_format(folder)
    except InputError:
        return False
    return True


def find_recordings(paths) -> list[Path]:
    """Each path is a recording or a folder of recordings (one level down), sorted by name."""
    found: list[Path] = []
    for path in paths:
        path = Path(path)
        if not path.exists():
            raise InputError(f"data.recordings: {path} does not exist")
        if path.is_dir() and _is_recording(path):
            found.append(path)
            continue
        inner = sorted(p for p in path.iterdir() if p.is_dir() and _is_recording(p)) if path.is_dir() else []
        if not inner:
            raise InputError(f"data.recordings: {path} is neither a recording (MonoNav or TUM layout) nor a folder of recordings")
        found.extend(inner)
    return found


def _group_key(folder: Path, split_by: str) -> str:
    if split_by == "seed":
        m = _SEED.search(folder.name)
        if m:
            return f"seed{int(m.group(1))}"
    return folder.name


def split_recordings(folders: list[Path], val_fraction: float, split_by: str, seed: int) -> tuple[list[Path], list[Path]]:
    """(train, val) recordings: whole groups, chosen by a seeded hash so adding data keeps old choices."""
    groups: dict[str, list[Path]] = {}
    for f in folders:
        groups.setdefault(_group_key(f, split_by), []).append(f)
    if len(groups) < 2:
        raise InputError(
            f"data: the split needs at least 2 {'world seeds' if split_by == 'seed' else 'recordings'} "
            f"(found {len(groups)} in {len(folders)} recording(s)); add recordings or set data.split_by: recording"
        )

    def rank(key: str) -> str:
        return hashlib.sha256(f"{seed}:{key}".encode()).hexdigest()

    keys = sorted(groups, key=rank)
    n_val = min(len(keys) - 1, max(1, round(val_fraction * len(keys))))
    val_keys = set(keys[:n_val])
    train = [f for k in sorted(groups) if k not in val_keys for f in groups[k]]
    val = [f for k in sorted(groups) if k in val_keys for f in groups[k]]
    return train, val


def _evenly(n: int, limit: Optional[int]) -> list[int]:
    if limit is None or n <= limit:
        return list(range(n))
    return sorted(set(np.linspace(0, n - 1, limit).round().astype(int).tolist()))


def _resampler(source: PinholeCamera, target: PinholeCamera, where: str) -> Optional[Callable]:
    """None when the cameras are equal, a resize when ``source`` is ``target`` at another size."""
    if same_camera(source, target):
        return None
    if same_camera(source.scaled(target.width, target.height), target):
        size = (target.width, target.height)

        def resize(image: np.ndarray, depth: np.ndarray):
            img = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
            dep = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST) if depth is not None else None
            return img, dep

        return resize
    raise InputError(
        f"{where}: its depth camera ({describe_camera(source)}) is not the model's input camera "
        f"({describe_camera(target)}) at any resolution; record the data in the model's camera "
        f"(record-training-data --view-camera) or set model.input_camera to match"
    )


def load_pairs(folders: list[Path], camera: PinholeCamera, min_depth_m: float, max_depth_m: float,
               max_frames: Optional[int] = None, teacher=None, progress=None) -> PairSet:
    """Every pair of ``folders`` in ``camera``; labels outside [min, max] depth become NaN."""
    images, depths, source = [], [], []
    names = []
    for r, folder in enumerate(folders):
        recording = read_recording(folder, pose_track=False)  # training views need not be a flight
        names.append(str(folder))
        if recording.has_depth:
            rec_images, rec_depths = _own_pairs(recording, camera, max_frames)
        elif teacher is not None:
            rec_images, rec_depths = _teacher_pairs(recording, camera, max_frames, teacher)
        else:
            raise InputError(
                f"{folder}: the recording has no depth images; label it with a teacher (teacher: {{type: "
                f"depth-anything, checkpoint: ...}} or --teacher) or record it with depth"
            )
        images.extend(rec_images)
        depths.extend(rec_depths)
        source.extend([r] * len(rec_images))
        if progress is not None:
            progress(r + 1, len(folders), len(images))
    if not images:
        raise InputError(f"data: no frames with depth in {len(folders)} recording(s)")
    depth = np.stack(depths).astype(np.float32)
    with np.errstate(invalid="ignore"):
        depth[~(np.isfinite(depth) & (depth >= min_depth_m) & (depth <= max_depth_m))] = np.nan
    return PairSet(np.stack(images), depth, np.asarray(source, np.int32), names)


def _own_pairs(recording, camera: PinholeCamera, max_frames: Optional[int]):
    resize = _resampler(recording.depth_camera.pinhole(), camera, str(recording.path))
    frames = [f for f in recording.frames if f.has_depth]
    out_images, out_depths = [], []
    for i in _evenly(len(frames), max_frames):
        frame = frames[i]
        image = frame.load_depth_image()
        depth = frame.load_depth()
        if image.shape[:2] != depth.shape:
            raise InputError(f"{frame.depth_path}: depth {depth.shape} and image {image.shape[:2]} differ in size")
        if resize is not None:
            image, depth = resize(image, depth)
        elif image.shape[:2] != camera.shape:
            raise InputError(f"{frame.depth_path}: image is {image.shape[1]}x{image.shape[0]}, the depth camera says "
                             f"{camera.width}x{camera.height}")
        out_images.append(image)
        out_depths.append(depth.astype(np.float32))
    return out_images, out_depths


def _teacher_pairs(recording, camera: PinholeCamera, max_frames: Optional[int], teacher):
    retarget = Retargeter(recording.camera, camera)
    uncovered = ~retarget.valid_mask(0)
    out_images, out_depths = [], []
    frames = list(recording.frames)
    for i in _evenly(len(frames), max_frames):
        frame = frames[i]
        image = retarget.remap(frame.load_image(), 0)
        view = View(image=image, camera=camera, T_world_camera=frame.T_world_camera, timestamp_s=frame.timestamp_s,
                    frame_index=frame.index)
        depth = np.array(teacher.estimate(view).depth_m, dtype=np.float32)
        if depth.shape != camera.shape:
            raise InputError(f"teacher: returned depth {depth.shape} for a {camera.width}x{camera.height} view")
        depth[uncovered] = np.nan
        out_images.append(image)
        out_depths.append(depth)
    return out_images, out_depths
