"""The MonoNav dataset layout: read and write.

Layout (facts from shared/datasets/mononav-demo-hallway/README.md, the original release)::

    crazyflie-rgb-images/crazyflie_frame-NNNNNN.rgb.jpg     raw camera image, BGR JPEG
    crazyflie-poses/crazyflie_frame-NNNNNN.pose.txt         4x4 camera -> RDF world, whitespace separated
    intrinsics.json                                         raw camera calibration
    kinect-rgb-images/kinect_frame-NNNNNN.rgb.jpg           derived: image retargeted to the Kinect camera
    kinect-depth-images/kinect_frame-NNNNNN.depth.npy       derived: uint16 millimetres, 0 = no depth

Two optional files of ours, absent from the original release:
``crazyflie-timestamps.txt`` (``NNNNNN seconds`` per line; without it frames are spaced
``frame_period_s`` apart) and ``kinect-intrinsics.json`` (the camera of the kinect-* folders when
it is not the Kinect default).
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from ..atomic import write_bytes_atomic, write_with_atomic
from ..camera import KINECT, CameraModel, PinholeCamera, load_intrinsics_json, save_intrinsics_json
from ..errors import InputError
from ..frames import T_world_camera_to_mononav_pose, mononav_pose_to_T_world_camera
from ..geometry import is_rigid
from .files import MAX_DEPTH_BYTES, MAX_LIST_BYTES, MAX_POSE_FILE_BYTES, read_regular_bytes, read_regular_text
from .recording import RecordedFrame, Recording, check_pose_track, image_problem, skip_or_raise

__all__ = ["RGB_DIR", "POSE_DIR", "KINECT_RGB_DIR", "KINECT_DEPTH_DIR", "INTRINSICS", "KINECT_INTRINSICS",
           "TIMESTAMPS", "DEFAULT_FRAME_PERIOD_S", "DEPTH_SCALE_MM", "POSE_TOLERANCE", "frame_stem",
           "is_mononav_folder", "depth_to_millimetres", "MonoNavWriter", "read_pose_file",
           "read_depth_mm_npy", "read_mononav"]

RGB_DIR = "crazyflie-rgb-images"
POSE_DIR = "crazyflie-poses"
KINECT_RGB_DIR = "kinect-rgb-images"
KINECT_DEPTH_DIR = "kinect-depth-images"
INTRINSICS = "intrinsics.json"
KINECT_INTRINSICS = "kinect-intrinsics.json"
TIMESTAMPS = "crazyflie-timestamps.txt"
DEFAULT_FRAME_PERIOD_S = 0.1  # assumed spacing when a recording has no timestamps file
DEPTH_SCALE_MM = 1000.0
POSE_TOLERANCE = 1e-4  # poses are written with ~16 digits; allow float32 round-off from other tools

_RGB_NAME = re.compile(r"^crazyflie_frame-(\d+)\.rgb\.jpg$")
_POSE_NAME = re.compile(r"^crazyflie_frame-(\d+)\.pose\.txt$")
_KINECT_RGB_NAME = re.compile(r"^kinect_frame-(\d+)\.rgb\.jpg$")
_KINECT_DEPTH_NAME = re.compile(r"^kinect_frame-(\d+)\.depth\.npy$")


def frame_stem(prefix: str, index: int) -> str:
    return f"{prefix}_frame-{int(index):06d}"


def is_mononav_folder(folder: str | os.PathLike[str]) -> bool:
    folder = Path(folder)
    return (folder / RGB_DIR).is_dir() or (folder / POSE_DIR).is_dir()


# -- writing ---------------------------------------------------------------------------------------


def _write_jpeg(path: Path, image_rgb: np.ndarray, quality: int) -> None:
    image_rgb = np.asarray(image_rgb)
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.dtype != np.uint8:
        raise ValueError(f"{path.name}: expected an HxWx3 uint8 RGB image, got {image_rgb.dtype} {image_rgb.shape}")
    ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise InputError(f"{path}: could not encode image")
    write_bytes_atomic(path, encoded.tobytes(), durable=False)  # complete or absent; per frame: not fsynced


def depth_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """float metres (NaN / <= 0 = none) -> uint16 millimetres (0 = none), clipped at 65.535 m."""
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    mm = np.where(valid, np.round(d * DEPTH_SCALE_MM), 0.0)
    return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)


class MonoNavWriter:
    """Writes frames, poses, intrinsics and the derived kinect-* folders of one recording."""

    def __init__(self, folder: str | os.PathLike[str], jpeg_quality: int = 95) -> None:
        self.folder = Path(folder)
        self.jpeg_quality = int(jpeg_quality)
        self._made: set[str] = set()

    def _dir(self, name: str) -> Path:
        path = self.folder / name
        if name not in self._made:
            path.mkdir(parents=True, exist_ok=True)
            self._made.add(name)
        return path

    def write_frame(self, index: int, image_rgb: np.ndarray, T_world_camera: np.ndarray, timestamp_s: Optional[float] = None) -> None:
        """The raw image (BGR JPEG) and its pose (MonoNav RDF world) for frame ``index``."""
        T = np.asarray(T_world_camera, dtype=np.float64)
        if T.shape != (4, 4) or not is_rigid(T, POSE_TOLERANCE):
            raise ValueError(f"frame {index}: T_world_camera must be a 4x4 rigid transform")
        image_path = self._dir(RGB_DIR) / f"{frame_stem('crazyflie', index)}.rgb.jpg"
        pose_path = self._dir(POSE_DIR) / f"{frame_stem('crazyflie', index)}.pose.txt"
        pose = T_world_camera_to_mononav_pose(T)
        _write_jpeg(image_path, image_rgb, self.jpeg_quality)
        try:
            write_with_atomic(pose_path, lambda tmp: np.savetxt(tmp, pose, fmt="%.18e"), durable=False)
            if timestamp_s is not None:
                self._append_line(self.folder / TIMESTAMPS, f"{int(index):06d} {float(timestamp_s):.6f}\n")
        except BaseException:
            # All or nothing: an image without its pose would make the recording unreadable.
            for path in (pose_path, image_path):
                path.unlink(missing_ok=True)
            raise

    @staticmethod
    def _append_line(path: Path, line: str) -> None:
        """Append one whole line: a failed write is cut back, so the file never ends in half a line."""
        with open(path, "ab", buffering=0) as f:
            size = f.tell()
            try:
                f.write(line.encode("utf-8"))
            except OSError:
                f.truncate(size)
                raise

    def write_intrinsics(self, camera: CameraModel, rms: Optional[float] = None) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / INTRINSICS
        write_with_atomic(path, lambda tmp: save_intrinsics_json(camera, tmp, rms=rms))
        return path

    def write_kinect(self, index: int, image_rgb: np.ndarray, depth_m: Optional[np.ndarray], camera: Optional[PinholeCamera] = None) -> None:
        """The retargeted image and its depth (uint16 mm, 0 = none) for frame ``index``.

        ``camera``: the camera of both (default the Kinect one); another camera is stored in
        kinect-intrinsics.json so the folders stay readable.
        """
        if image_rgb is not None:
            _write_jpeg(self._dir(KINECT_RGB_DIR) / f"{frame_stem('kinect', index)}.rgb.jpg", image_rgb, self.jpeg_quality)
        if depth_m is not None:
            mm = depth_to_millimetres(depth_m)
            write_with_atomic(self._dir(KINECT_DEPTH_DIR) / f"{frame_stem('kinect', index)}.depth.npy",
                              lambda tmp: np.save(tmp, mm), durable=False)
        if camera is not None and camera.pinhole() != KINECT and not (self.folder / KINECT_INTRINSICS).exists():
            write_with_atomic(self.folder / KINECT_INTRINSICS, lambda tmp: save_intrinsics_json(camera.pinhole(), tmp))


# -- reading ---------------------------------------------------------------------------------------


def read_pose_file(path: Path) -> np.ndarray:
    """A 4x4 pose file; InputError naming the file and line when malformed."""
    try:
        text = read_regular_text(path, "pose file", MAX_POSE_FILE_BYTES)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text pose file (binary byte 0x{exc.object[exc.start]:02x} at offset "
                         f"{exc.start}); expected 4 lines of 4 numbers") from None
    rows = []
    for line_number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise InputError(f"{path}:{line_number}: expected 4 numbers, got {_shown(parts)}") from None
        if len(values) != 4:
            raise InputError(f"{path}:{line_number}: expected 4 numbers, got {len(values)}")
        if not all(np.isfinite(values)):
            raise InputError(f"{path}:{line_number}: NaN or inf in pose")
        rows.append(values)
        if len(rows) > 4:
            raise InputError(f"{path}:{line_number}: expected a 4x4 matrix, found a fifth row")
    if len(rows) != 4:
        raise InputError(f"{path}: expected a 4x4 matrix (4 rows), got {len(rows)} rows")
    pose = np.array(rows)
    if not np.allclose(pose[3], (0, 0, 0, 1), atol=POSE_TOLERANCE):
        raise InputError(f"{path}:4: last row must be 0 0 0 1, got {' '.join(f'{v:g}' for v in pose[3])}")
    if not is_rigid(pose, POSE_TOLERANCE):
        raise InputError(f"{path}: rotation part is not orthonormal with determinant +1")
    return pose


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _shown(parts: list[str]) -> str:
    """A malformed pose line as the error shows it. Quoted only when it is plainly a pose row with
    a typo (4 short fields, at least 3 of them numbers); anything else is described, not quoted,
    since a pose file linked to another file (/etc/passwd) must not leak its contents."""
    numbers = sum(_is_number(v) for v in parts)
    if len(parts) == 4 and numbers >= 3 and all(len(v) <= 32 for v in parts):
        return repr(" ".join(parts))
    column = next(i for i, v in enumerate(parts, start=1) if not _is_number(v))
    return f"{len(parts)} field{'s' if len(parts) != 1 else ''} (field {column} is not a number; not shown)"


def read_depth_mm_npy(path: Path) -> np.ndarray:
    """A kinect-depth .npy (uint16 mm, 0 = none) as float32 metres with NaN = none."""
    raw = read_regular_bytes(path, "depth file", MAX_DEPTH_BYTES)
    try:
        data = np.load(io.BytesIO(raw), allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path}: unreadable depth file ({exc})") from None
    if data.ndim != 2 or not np.issubdtype(data.dtype, np.integer):
        raise InputError(f"{path}: expected a 2-D integer array of millimetres, got {data.dtype} {data.shape}")
    depth = data.astype(np.float32) / np.float32(DEPTH_SCALE_MM)
    depth[data <= 0] = np.nan
    return depth


def _index_files(folder: Path, pattern: re.Pattern[str]) -> dict[int, Path]:
    out: dict[int, Path] = {}
    if not folder.is_dir():
        return out
    for path in sorted(folder.iterdir()):
        m = pattern.match(path.name)
        if m is None:
            continue
        out[int(m.group(1))] = path
    return out


def _read_timestamps(path: Path, lenient: bool, skipped: list[str]) -> dict[int, float]:
    """INDEX -> seconds. NaN/inf times and an index given twice are errors (lenient: skipped);
    that times increase with the index is checked once the frames are known."""
    out: dict[int, float] = {}
    if not os.path.lexists(path):
        return out
    try:
        text = read_regular_text(path, "timestamps file", MAX_LIST_BYTES)
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read timestamps (not UTF-8 text)") from None
    first_line: dict[int, int] = {}
    for line_number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        try:
            if len(parts) != 2:
                raise ValueError
            index, seconds = int(parts[0]), float(parts[1])
        except ValueError:
            skip_or_raise(f"{path}:{line_number}: expected 'INDEX SECONDS', got {len(parts)} field{'s' if len(parts) != 1 else ''} that "
                          "do not read as an index and seconds", lenient, skipped)  # not quoted: the file may be linked to another
            continue
        if not np.isfinite(seconds):
            skip_or_raise(f"{path}:{line_number}: time of frame {index} is {parts[1]}; expected finite seconds", lenient, skipped)
            continue
        if index in out:
            skip_or_raise(f"{path}:{line_number}: frame {index} given twice (first on line {first_line[index]})", lenient, skipped)
            continue
        out[index], first_line[index] = seconds, line_number
    return out


def _check_time_order(frames: list[Any], path: Path, lenient: bool, skipped: list[str]) -> list[Any]:
    """Frames (in index order) whose timestamps strictly increase; a frame going back in time is
    an error (lenient: dropped), since the loop's clock would run backwards."""
    kept: list[Any] = []
    for f in frames:
        if kept and not f.timestamp_s > kept[-1].timestamp_s:
            skip_or_raise(f"{path}: frame {f.index} at {f.timestamp_s:.6f} s is not after frame {kept[-1].index} "
                          f"at {kept[-1].timestamp_s:.6f} s; expected increasing times", lenient, skipped)
            continue
        kept.append(f)
    return kept


def read_mononav(
    folder: str | os.PathLike[str],
    lenient: bool = False,
    camera: Optional[CameraModel] = None,
    frame_period_s: float = DEFAULT_FRAME_PERIOD_S,
    check_images: Optional[bool] = None,
    pose_track: bool = True,
) -> Recording:
    """Read a MonoNav-layout folder.

    Poses are read and checked now; images load lazily (``RecordedFrame.load_image``).
    ``lenient``: frames with a missing or malformed file are skipped with a warning (and, since
    a skip must happen before playback, every image gets a cheap decode check) instead of
    raising InputError. ``camera`` overrides intrinsics.json.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: dataset folder not found")
    if not (folder / RGB_DIR).is_dir():
        raise InputError(f"{folder}: not a MonoNav dataset (no {RGB_DIR}/ folder)")
    if not (folder / POSE_DIR).is_dir():
        raise InputError(f"{folder}: MonoNav dataset without poses (no {POSE_DIR}/ folder)")
    if camera is None:
        intrinsics = folder / INTRINSICS
        if not os.path.lexists(intrinsics):
            raise InputError(f"{intrinsics}: missing (the raw camera calibration; write one with `mononav calibrate`)")
        try:
            camera = load_intrinsics_json(intrinsics, image_dir=folder / RGB_DIR)  # the original's has no size
        except ValueError as exc:
            raise InputError(str(exc)) from None
    skipped: list[str] = []
    images = _index_files(folder / RGB_DIR, _RGB_NAME)
    poses = _index_files(folder / POSE_DIR, _POSE_NAME)
    if not images:
        raise InputError(f"{folder / RGB_DIR}: no crazyflie_frame-NNNNNN.rgb.jpg images")
    depths = _index_files(folder / KINECT_DEPTH_DIR, _KINECT_DEPTH_NAME)
    kinect_images = _index_files(folder / KINECT_RGB_DIR, _KINECT_RGB_NAME)
    depth_camera = None
    if depths:
        kinect_json = folder / KINECT_INTRINSICS
        try:
            depth_camera = load_intrinsics_json(kinect_json, image_dir=folder / KINECT_RGB_DIR).pinhole() if os.path.lexists(kinect_json) else KINECT
        except ValueError as exc:
            raise InputError(str(exc)) from None
    timestamps = _read_timestamps(folder / TIMESTAMPS, lenient, skipped)
    check = lenient if check_images is None else check_images

    frames = []
    for index in sorted(set(images) | set(poses)):
        if index not in images:
            skip_or_raise(f"{poses[index]}: pose without image (expected {folder / RGB_DIR / (frame_stem('crazyflie', index) + '.rgb.jpg')})", lenient, skipped)
            continue
        if index not in poses:
            skip_or_raise(f"{images[index]}: image without pose (expected {folder / POSE_DIR / (frame_stem('crazyflie', index) + '.pose.txt')})", lenient, skipped)
            continue
        try:
            pose = read_pose_file(poses[index])
        except InputError as exc:
            skip_or_raise(str(exc), lenient, skipped)
            continue
        problem = image_problem(images[index]) if check else None
        if problem is not None:
            skip_or_raise(problem, lenient, skipped)
            continue
        depth_path = depths.get(index)
        kinect_image = kinect_images.get(index)
        frames.append(
            RecordedFrame(
                index=index,
                timestamp_s=timestamps.get(index, index * frame_period_s),
                T_world_camera=mononav_pose_to_T_world_camera(pose),
                image_path=images[index],
                depth_path=depth_path,
                depth_image_path=kinect_image,
                depth_reader=read_depth_mm_npy,
            )
        )
    frames = _check_time_order(frames, folder / TIMESTAMPS, lenient, skipped)
    frames = check_pose_track(frames, lambda f: str(poses[f.index]), lenient, skipped, track=pose_track)
    if not frames:
        raise InputError(f"{folder}: no usable frames" + (f" ({len(skipped)} skipped)" if skipped else ""))
    gaps = [b for a, b in zip(frames, frames[1:]) if b.index != a.index + 1]
    info = {"index_gaps": [g.index for g in gaps]} if gaps else {}
    return Recording(
        path=folder,
        format="mononav",
        camera=camera,
        frames=tuple(frames),
        depth_camera=depth_camera,
        skipped=tuple(skipped),
        info=info,
    )
