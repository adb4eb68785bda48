"""A recording read from disk: frames, poses and optional depth, loaded lazily.

Shared by every dataset layout (MonoNav, TUM RGB-D). Poses are already converted to our
convention (``T_world_camera``: optical RDF camera -> z-up world); images load as HxWx3 uint8
RGB and depth as HxW float32 metres with NaN for "no depth".
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Optional

import cv2
import numpy as np

from ..camera import CameraModel
from ..errors import InputError
from .files import MAX_IMAGE_BYTES, read_regular_bytes

__all__ = ["DatasetWarning", "MAX_POSITION_M", "MAX_SPEED_M_S", "POSE_STEP_SLACK_M", "image_bytes", "read_rgb",
           "image_is_readable", "image_problem", "RecordedFrame", "Recording", "check_pose_track", "skip_or_raise"]

# Plausible poses (every reader checks its frames' camera poses against these, issue 24 N14).
# A recording's world is local (the readers anchor it at the first frame, or it is the
# recorder's odometry frame): a camera farther than MAX_POSITION_M from its origin is a broken
# pose, not a flight. Between consecutive frames the camera may move at most
# POSE_STEP_SLACK_M + MAX_SPEED_M_S x (their time step): 100 m/s is several times any drone
# dataset's speed, and the 1 m slack absorbs an odometry reset or a stamp that is off.
MAX_POSITION_M = 1.0e6
MAX_SPEED_M_S = 100.0
POSE_STEP_SLACK_M = 1.0


class DatasetWarning(UserWarning):
    """A problem in a recording that lenient reading skipped."""


_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"
_PNG_START, _PNG_END = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"


def image_bytes(path: Path) -> bytes:
    """The file's bytes, or InputError saying why it cannot be read or is cut short.

    A truncated JPEG/PNG would decode as a partly grey image (and libjpeg would print warnings),
    so the end marker is checked before decoding: JPEG ends in EOI (FF D9, trailing padding
    allowed), PNG in its IEND chunk. Only a regular file of at most MAX_IMAGE_BYTES is read, and
    an empty one is refused before OpenCV sees it."""
    path = Path(path)
    data = read_regular_bytes(path, "image file", MAX_IMAGE_BYTES)  # no FIFO, device or huge file
    if not data:  # OpenCV would raise on an empty buffer (a traceback, not a message)
        raise InputError(f"{path}: empty image file (0 bytes); expected a JPEG or PNG image")
    if data.startswith(_JPEG_START):
        if not data.rstrip(b"\x00\r\n ").endswith(_JPEG_END):
            raise InputError(f"{path}: truncated JPEG (no end-of-image marker; {len(data)} bytes)")
    elif data.startswith(_PNG_START):
        if not data.rstrip(b"\x00").endswith(_PNG_END):
            raise InputError(f"{path}: truncated PNG (no IEND chunk; {len(data)} bytes)")
    return data


def read_rgb(path: Path) -> np.ndarray:
    """An image file as HxWx3 uint8 RGB, or InputError naming the file."""
    data = image_bytes(path)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: unreadable image (not a valid JPEG/PNG file)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def image_is_readable(path: Path) -> bool:
    """Cheap decode check (reduced-size decode) used by lenient reading."""
    return image_problem(path) is None


def image_problem(path: Path) -> str | None:
    """Why ``path`` cannot be used as an image (one line naming it), or None when it decodes."""
    try:
        data = image_bytes(path)
    except InputError as exc:
        return str(exc)
    if cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8) is None:
        return f"{path}: unreadable image (not a valid JPEG/PNG file)"
    return None


@dataclass(frozen=True)
class RecordedFrame:
    """One recorded camera frame.

    ``image_path``: the raw image in ``Recording.camera``. ``depth_path`` / ``depth_image_path``:
    a depth image and the colour image that matches it pixel for pixel, both in
    ``Recording.depth_camera`` (for the MonoNav layout the kinect-* folders, for TUM the
    registered depth and the same RGB image). ``T_world_camera``: pose of the optical camera.
    """

    index: int
    timestamp_s: float
    T_world_camera: np.ndarray
    image_path: Path
    depth_path: Optional[Path] = None
    depth_image_path: Optional[Path] = None
    depth_reader: Optional[Callable[[Path], np.ndarray]] = field(default=None, repr=False, compare=False)

    @property
    def has_depth(self) -> bool:
        return self.depth_path is not None

    def load_image(self) -> np.ndarray:
        return read_rgb(self.image_path)

    def load_depth_image(self) -> np.ndarray:
        """The colour image in the depth camera (RGB)."""
        if self.depth_image_path is None:
            raise InputError(f"frame {self.index}: the recording has no image matching its depth")
        return read_rgb(self.depth_image_path)

    def load_depth(self) -> Optional[np.ndarray]:
        """HxW float32 metres (NaN = no depth), or None when the frame has no depth."""
        if self.depth_path is None or self.depth_reader is None:
            return None
        return self.depth_reader(self.depth_path)


@dataclass(frozen=True)
class Recording:
    """A recorded sequence. ``frames`` are sorted by timestamp (MonoNav: by index).

    ``camera``: the camera of the raw images. ``depth_camera``: the camera of the
    depth images (None when there is no depth). ``skipped``: messages for everything lenient
    reading dropped.
    """

    path: Path
    format: str
    camera: CameraModel
    frames: tuple[RecordedFrame, ...]
    depth_camera: Optional[CameraModel] = None
    skipped: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[RecordedFrame]:
        return iter(self.frames)

    def __getitem__(self, i: int) -> RecordedFrame:
        return self.frames[i]

    @property
    def has_depth(self) -> bool:
        return self.depth_camera is not None and any(f.has_depth for f in self.frames)

    def positions_world_m(self) -> np.ndarray:
        """(N, 3) camera positions in the world frame."""
        return np.array([f.T_world_camera[:3, 3] for f in self.frames]).reshape(-1, 3)

    def select(self, start: int = 0, stop: Optional[int] = None, stride: int = 1) -> "Recording":
        """A sub-sequence by position in ``frames`` (python slice semantics)."""
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        from dataclasses import replace

        return replace(self, frames=tuple(self.frames[start:stop:stride]))


def check_pose_track(frames: Iterable[RecordedFrame], where: Callable[[RecordedFrame], str], lenient: bool, skipped: list[str],
                     track: bool = True) -> list[Any]:
    """The frames (in time order) whose camera poses are plausible: finite, within MAX_POSITION_M
    of the world's origin, and moved at most POSE_STEP_SLACK_M + MAX_SPEED_M_S x dt from the
    previous kept frame (``track``; False for independent views, such as training data, whose
    poses are not a flight). Others are an error naming ``where(frame)`` (the file) and the frame
    (lenient: dropped, and the next frame is compared with the last kept one)."""
    kept: list[Any] = []
    for f in frames:
        T = np.asarray(f.T_world_camera, dtype=np.float64)
        problem = None
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            problem = "the pose holds NaN or inf"
        else:
            distance = float(np.linalg.norm(T[:3, 3]))
            if distance > MAX_POSITION_M:
                problem = (f"the camera is {distance:.3g} m from the world's origin, beyond the bound of "
                           f"{MAX_POSITION_M:g} m (a broken pose)")
            elif kept and track:
                previous = kept[-1]
                dt = max(0.0, float(f.timestamp_s) - float(previous.timestamp_s))
                step = float(np.linalg.norm(T[:3, 3] - np.asarray(previous.T_world_camera)[:3, 3]))
                allowed = POSE_STEP_SLACK_M + MAX_SPEED_M_S * dt
                if step > allowed:
                    problem = (f"the camera jumps {step:.3g} m in {dt:.3g} s from frame {previous.index}, beyond the "
                               f"bound of {POSE_STEP_SLACK_M:g} m + {MAX_SPEED_M_S:g} m/s x the time step "
                               f"({allowed:.3g} m)")
        if problem is not None:
            skip_or_raise(f"{where(f)}: frame {f.index}: {problem}", lenient, skipped)
            continue
        kept.append(f)
    return kept


def skip_or_raise(message: str, lenient: bool, skipped: list[str]) -> None:
    """Lenient reading records and warns; strict reading raises InputError."""
    if not lenient:
        raise InputError(message)
    skipped.append(message)
    warnings.warn(f"skipped: {message}", DatasetWarning, stacklevel=3)
