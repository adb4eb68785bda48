"""A recording read from disk: frames, poses and optional depth, loaded lazily.

Shared by every dataset layout (MonoNav, TUM RGB-D). Poses are already converted to our
convention (``T_world_camera``: optical RDF camera -> z-up world); images load as HxWx3 uint8
RGB and depth as HxW float32 metres with NaN for "no depth".
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional

import cv2
import numpy as np

from ..camera import CameraModel
from ..errors import InputError

__all__ = ["DatasetWarning", "image_bytes", "read_rgb", "image_is_readable", "image_problem",
           "RecordedFrame", "Recording", "skip_or_raise"]


class DatasetWarning(UserWarning):
    """A problem in a recording that lenient reading skipped."""


_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"
_PNG_START, _PNG_END = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"


def image_bytes(path: Path) -> bytes:
    """The file's bytes, or InputError saying why it cannot be read or is cut short.

    A truncated JPEG/PNG would decode as a partly grey image (and libjpeg would print warnings),
    so the end marker is checked before decoding: JPEG ends in EOI (FF D9, trailing padding
    allowed), PNG in its IEND chunk."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: image file missing") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read image ({exc.strerror or type(exc).__name__})") from None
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
    info: dict = field(default_factory=dict)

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


def skip_or_raise(message: str, lenient: bool, skipped: list[str]) -> None:
    """Lenient reading records and warns; strict reading raises InputError."""
    if not lenient:
        raise InputError(message)
    skipped.append(message)
    warnings.warn(f"skipped: {message}", DatasetWarning, stacklevel=3)
