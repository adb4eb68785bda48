"""Reading the TUM RGB-D benchmark layout.

Facts from the benchmark's file-format page (Sturm et al., IROS 2012):
- ``rgb.txt`` / ``depth.txt``: ``timestamp filename`` per line, ``#`` comments;
- ``groundtruth.txt``: ``timestamp tx ty tz qx qy qz qw``, the pose of the colour camera's
  optical centre (optical frame, as OpenCV) in the motion-capture world;
- depth PNGs are 16-bit, 5000 units per metre, 0 = no depth, registered to the colour image;
- colour and depth are not captured at the same instants, so frames are associated by nearest
  timestamp within a maximum difference (the benchmark's associate.py uses 0.02 s).

World frame. The motion-capture world is arbitrary (its z is not guaranteed to be up). With
``world="first_camera"`` (the default) we re-anchor it: our world's origin is the first frame's
camera, x along that camera's optical axis, y to its left, z along its up (-y optical). So z is
"up" only as far as the first camera was level; heights are relative to the first camera.
With ``world="tum"`` the mocap world is kept as is (z not up in general).

Camera. Unless ``camera`` is given or the folder holds an ``intrinsics.json``, the benchmark's
recommended "ROS default" intrinsics are used (fx = fy = 525, cx 319.5, cy 239.5), the ones the
pre-registered depth images fit without undistortion.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..camera import KINECT, CameraModel, load_intrinsics_json
from ..errors import InputError
from ..frames import T_BODY_CAMERA_FORWARD
from ..geometry import invert, make_transform
from .files import MAX_LIST_BYTES, read_regular_text
from .recording import RecordedFrame, Recording, check_pose_track, image_bytes, image_problem, skip_or_raise

__all__ = ["DEPTH_SCALE", "DEFAULT_MAX_DIFFERENCE_S", "WORLD_MODES", "is_tum_folder", "associate_one_to_one",
           "read_depth_png", "read_tum"]

DEPTH_SCALE = 5000.0  # TUM depth PNG units per metre
DEFAULT_MAX_DIFFERENCE_S = 0.02
WORLD_MODES = ("first_camera", "tum")


def is_tum_folder(folder: str | os.PathLike[str]) -> bool:
    return os.path.lexists(Path(folder) / "rgb.txt")  # a FIFO or device is refused when read, naming it


def _read_list(path: Path, columns: int, lenient: bool, skipped: list[str]) -> list[tuple[float, list[str]]]:
    """Rows of ``timestamp value...`` with ``columns`` values; file:line errors."""
    try:
        text = read_regular_text(path, "list file", MAX_LIST_BYTES)  # no FIFO, device or huge file
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})") from None
    rows = []
    for line_number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        parts = stripped.replace(",", " ").split()
        # Problems are described, never quoted: a list linked to another file must not leak it.
        if len(parts) != columns + 1:
            skip_or_raise(f"{path}:{line_number}: expected {columns + 1} fields, got {len(parts)}", lenient, skipped)
            continue
        try:
            stamp = float(parts[0])
        except ValueError:
            skip_or_raise(f"{path}:{line_number}: could not convert string to float: the timestamp (field 1) "
                          "is not a number", lenient, skipped)
            continue
        if not np.isfinite(stamp):
            skip_or_raise(f"{path}:{line_number}: timestamp is not finite", lenient, skipped)
            continue
        rows.append((stamp, parts[1:]))
    return rows


def _read_groundtruth(path: Path, lenient: bool, skipped: list[str]) -> tuple[np.ndarray, np.ndarray, Rotation]:
    rows = _read_list(path, 7, lenient, skipped)
    stamps: list[float] = []
    positions: list[np.ndarray] = []
    quats: list[np.ndarray] = []
    for line_number, (stamp, values) in enumerate(rows, start=1):
        try:
            try:
                v = np.array([float(x) for x in values])
            except ValueError:
                raise ValueError("tx ty tz qx qy qz qw must be numbers") from None
            if not np.all(np.isfinite(v)):
                raise ValueError("NaN or inf")
            q = v[3:]
            if abs(np.linalg.norm(q) - 1.0) > 1e-2:
                raise ValueError(f"quaternion (qx qy qz qw) not unit length (norm {np.linalg.norm(q):.4f})")
        except ValueError as exc:
            skip_or_raise(f"{path}: pose at t={stamp:.6f}: {exc}", lenient, skipped)
            continue
        stamps.append(stamp)
        positions.append(v[:3])
        quats.append(q / np.linalg.norm(q))
    if not stamps:
        raise InputError(f"{path}: no poses (expected lines 'timestamp tx ty tz qx qy qz qw')")
    order = np.argsort(stamps)
    sorted_stamps = np.asarray(stamps)[order]
    keep = np.concatenate([[True], np.diff(sorted_stamps) > 0])  # Slerp needs strictly increasing times
    return sorted_stamps[keep], np.asarray(positions)[order][keep], Rotation.from_quat(np.asarray(quats)[order][keep])


def _member(folder: Path, name: str) -> Path | None:
    """``folder / name`` when ``name`` is a relative path that stays inside the dataset folder
    (no absolute path, no ``..`` climbing out of it), else None. The test is on the name, so a
    folder the user linked into the dataset (rgb -> /data/rgb) still reads."""
    if Path(name).is_absolute() or os.path.isabs(name):
        return None
    normal = os.path.normpath(name)
    if normal == ".." or normal.startswith(".." + os.sep):
        return None
    return folder / normal


def _nearest(sorted_stamps: np.ndarray, t: float) -> int:
    i = int(np.searchsorted(sorted_stamps, t))
    candidates = [j for j in (i - 1, i) if 0 <= j < len(sorted_stamps)]
    return min(candidates, key=lambda j: abs(sorted_stamps[j] - t))


def associate_one_to_one(a_stamps: np.ndarray, b_stamps: np.ndarray, max_difference_s: float) -> dict[int, int]:
    """Pairs (index in a -> index in b) by increasing time difference, each used at most once.

    The benchmark's associate.py matches this way, so one depth image never serves two colour
    frames. Only the two neighbours in time of each ``a`` are candidates.
    """
    candidates = []
    for i, t in enumerate(a_stamps):
        k = int(np.searchsorted(b_stamps, t))
        for j in (k - 1, k):
            if 0 <= j < len(b_stamps) and abs(b_stamps[j] - t) <= max_difference_s:
                candidates.append((abs(b_stamps[j] - t), i, j))
    pairs: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in sorted(candidates):
        if i not in pairs and j not in used:
            pairs[i] = j
            used.add(j)
    return pairs


def read_depth_png(path: Path) -> np.ndarray:
    """A TUM depth PNG (uint16, 5000 per metre, 0 = none) as float32 metres, NaN = none."""
    data = cv2.imdecode(np.frombuffer(image_bytes(path), np.uint8), cv2.IMREAD_UNCHANGED)  # a cut file is refused
    if data is None:
        raise InputError(f"{path}: unreadable depth image (expected a 16-bit PNG)")
    if data.ndim != 2 or data.dtype != np.uint16:
        raise InputError(f"{path}: expected a single-channel 16-bit depth PNG, got {data.dtype} {data.shape}")
    depth = data.astype(np.float32) / np.float32(DEPTH_SCALE)
    depth[data == 0] = np.nan
    return depth


def read_tum(
    folder: str | os.PathLike[str],
    lenient: bool = False,
    camera: Optional[CameraModel] = None,
    max_difference_s: float = DEFAULT_MAX_DIFFERENCE_S,
    world: str = "first_camera",
    check_images: Optional[bool] = None,
    pose_track: bool = True,
) -> Recording:
    """Read a TUM RGB-D sequence folder (rgb.txt, depth.txt, groundtruth.txt).

    Each colour frame is associated with a depth image (nearest in time, one to one) and gets its pose interpolated
    (linear position, slerp rotation) between the ground-truth samples around it; a frame is
    dropped when no depth image or no ground-truth sample lies within ``max_difference_s``
    (counted in ``info``). Without depth.txt the frames have no depth.
    """
    folder = Path(folder)
    if world not in WORLD_MODES:
        raise ValueError(f"world must be one of {WORLD_MODES}, got {world!r}")
    if not folder.is_dir():
        raise InputError(f"{folder}: dataset folder not found")
    if not os.path.lexists(folder / "rgb.txt"):
        raise InputError(f"{folder}: not a TUM RGB-D folder (no rgb.txt)")
    if not os.path.lexists(folder / "groundtruth.txt"):
        raise InputError(f"{folder / 'groundtruth.txt'}: missing (poses are required)")
    if camera is None:
        intrinsics = folder / "intrinsics.json"
        try:
            camera = load_intrinsics_json(intrinsics, image_dir=folder / "rgb") if os.path.lexists(intrinsics) else KINECT
        except ValueError as exc:
            raise InputError(str(exc)) from None
    skipped: list[str] = []
    rgb = _read_list(folder / "rgb.txt", 1, lenient, skipped)
    has_depth_list = os.path.lexists(folder / "depth.txt")
    depth = _read_list(folder / "depth.txt", 1, lenient, skipped) if has_depth_list else []
    gt_stamps, gt_positions, gt_rotations = _read_groundtruth(folder / "groundtruth.txt", lenient, skipped)
    slerp = Slerp(gt_stamps, gt_rotations) if len(gt_stamps) > 1 else None
    depth.sort(key=lambda r: r[0])
    depth_stamps = np.array([r[0] for r in depth])
    check = lenient if check_images is None else check_images

    rgb.sort(key=lambda r: r[0])
    depth_of = associate_one_to_one(np.array([r[0] for r in rgb]), depth_stamps, max_difference_s)
    frames: list[Any] = []
    no_pose = no_depth = 0
    T_tum_cam0_inv = None
    for n, (stamp, (name,)) in enumerate(rgb):
        image_path = _member(folder, name)
        if image_path is None:
            skip_or_raise(f"{folder / 'rgb.txt'}: t={stamp:.6f}: image {name!r} lies outside the dataset folder; "
                          "expected a path relative to it", lenient, skipped)
            continue
        if not os.path.lexists(image_path):  # a device or FIFO: refused, named, when the image is read
            skip_or_raise(f"{folder / 'rgb.txt'}: t={stamp:.6f}: image {image_path} missing", lenient, skipped)
            continue
        problem = image_problem(image_path) if check else None
        if problem is not None:
            skip_or_raise(problem, lenient, skipped)
            continue
        # Pose: interpolate between bracketing samples, each within max_difference_s.
        i = int(np.searchsorted(gt_stamps, stamp))
        if 0 < i < len(gt_stamps) and stamp - gt_stamps[i - 1] <= max_difference_s and gt_stamps[i] - stamp <= max_difference_s:
            a, b = gt_stamps[i - 1], gt_stamps[i]
            w = (stamp - a) / (b - a)
            position = (1 - w) * gt_positions[i - 1] + w * gt_positions[i]
            assert slerp is not None  # two bracketing samples: there is more than one
            rotation = slerp([stamp]).as_matrix()[0]
        else:
            j = _nearest(gt_stamps, stamp)
            if abs(gt_stamps[j] - stamp) > max_difference_s:
                no_pose += 1
                continue
            position, rotation = gt_positions[j], gt_rotations[j].as_matrix()
        T_tum_camera = make_transform(rotation, position)
        depth_path = None
        if has_depth_list:
            k = depth_of.get(n)
            if k is None:
                no_depth += 1
                continue
            depth_path = _member(folder, depth[k][1][0])
            if depth_path is None:
                skip_or_raise(f"{folder / 'depth.txt'}: t={depth[k][0]:.6f}: depth image {depth[k][1][0]!r} lies outside "
                              "the dataset folder; expected a path relative to it", lenient, skipped)
                continue
            if not os.path.lexists(depth_path):
                skip_or_raise(f"{folder / 'depth.txt'}: t={depth[k][0]:.6f}: depth image {depth_path} missing", lenient, skipped)
                continue
        if world == "first_camera":
            if T_tum_cam0_inv is None:
                T_tum_cam0_inv = invert(T_tum_camera)
            T_world_camera = T_BODY_CAMERA_FORWARD @ T_tum_cam0_inv @ T_tum_camera
        else:
            T_world_camera = T_tum_camera
        frames.append(
            RecordedFrame(
                index=len(frames),
                timestamp_s=stamp,
                T_world_camera=T_world_camera,
                image_path=image_path,
                depth_path=depth_path,
                depth_image_path=image_path if depth_path is not None else None,
                depth_reader=read_depth_png,
            )
        )
    if not frames:
        raise InputError(
            f"{folder}: no frame could be associated ({no_pose} without a pose and {no_depth} without depth "
            f"within {max_difference_s} s)"
        )
    t0 = frames[0].timestamp_s
    from dataclasses import replace

    frames = [replace(f, timestamp_s=f.timestamp_s - t0) for f in frames]
    frames = check_pose_track(frames, lambda f: f"{folder / 'groundtruth.txt'} (the pose at t={f.timestamp_s + t0:.6f})",
                              lenient, skipped, track=pose_track)
    if not frames:
        raise InputError(f"{folder}: no frame with a plausible pose ({len(skipped)} skipped)")
    depth_camera = camera if any(f.has_depth for f in frames) else None
    return Recording(
        path=folder,
        format="tum",
        camera=camera,
        frames=tuple(frames),
        depth_camera=depth_camera,
        skipped=tuple(skipped),
        info={"time_origin_s": t0, "dropped_no_pose": no_pose, "dropped_no_depth": no_depth, "world": world},
    )
