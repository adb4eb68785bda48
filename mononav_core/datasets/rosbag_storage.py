"""A bag opened for reading: what counts as one, checks before opening, and lazily loaded BagFrames."""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..errors import InputError
from .files import MiB, file_problem
from .recording import RecordedFrame
from .rosbag_messages import decode_depth, decode_image

__all__ = ["ROSBAG_SUFFIXES", "is_rosbag", "one_line", "open_reader", "list_topics", "BagSource", "BagFrame"]


ROSBAG_SUFFIXES = (".bag", ".mcap", ".db3")


def is_rosbag(path: str | os.PathLike[str]) -> bool:
    """A rosbag2 folder (metadata.yaml) or a .bag / .mcap / .db3 file."""
    path = Path(path)
    if path.is_dir():
        return os.path.lexists(path / "metadata.yaml")
    # A bag name that is a FIFO or a device is still a bag to refuse (by _storage_problem), naming it.
    return os.path.lexists(path) and path.suffix.lower() in ROSBAG_SUFFIXES


_MAX_METADATA_BYTES = 16 * MiB


def _storage_problem(path: Path) -> Optional[str]:
    """Why the bag's files must not be opened (one line naming the file), or None: every file of
    it must be a regular file (a FIFO blocks the reader for ever, /dev/zero is read without end);
    metadata.yaml is also bounded in size. The storage files themselves are not (bags are large)."""
    if not path.is_dir():
        problem = file_problem(path, 1 << 62)
        return None if problem is None else f"{path}: bag file {problem}"
    problem = file_problem(path / "metadata.yaml", _MAX_METADATA_BYTES)
    if problem is not None:
        return f"{path / 'metadata.yaml'}: {problem}"
    for member in sorted(path.iterdir()):
        if member.suffix.lower() in ROSBAG_SUFFIXES or member.suffix.lower() in (".zstd", ".zst"):
            problem = file_problem(member, 1 << 62)
            if problem is not None:
                return f"{member}: bag storage file {problem}"
    return None


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def open_reader(path: Path) -> Any:
    """An opened rosbags AnyReader, or InputError saying why the bag cannot be read."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError(f"{path}: reading ROS bags needs the rosbags package; "
                         "install it with: pip install 'mononav[rosbag]'") from None
    problem = _storage_problem(path)
    if problem is not None:
        raise InputError(problem)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # the library's errors differ by storage; every one means the same to a user
        raise InputError(f"{path}: cannot read the bag ({one_line(exc)})") from None
    return reader


def list_topics(path: str | os.PathLike[str]) -> dict[str, str]:
    """topic -> message type of a bag."""
    reader = open_reader(Path(path))
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


class BagSource:
    """One bag opened for reading on first use and shared by a recording's frames."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._reader = None
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:  # a recording sent to another process reopens the bag there
        return {"path": self.path}

    def __setstate__(self, state: dict[str, Any]) -> None:
        type(self).__init__(self, state["path"])

    def reader(self) -> Any:
        if self._reader is None:
            self._reader = open_reader(self.path)
        return self._reader

    def message(self, topic: str, log_time_ns: int, ordinal: int) -> Any:
        """The message of ``topic`` logged at ``log_time_ns`` (the ``ordinal``-th at that time), deserialized."""
        with self._lock:
            reader = self.reader()
            connections = [c for c in reader.connections if c.topic == topic]
            try:
                found = 0
                for connection, _, raw in reader.messages(connections, start=log_time_ns, stop=log_time_ns + 1):
                    if found == ordinal:
                        return reader.deserialize(raw, connection.msgtype), connection.msgtype
                    found += 1
            except InputError:
                raise
            except Exception as exc:
                raise InputError(f"{self.path}: {topic} at {log_time_ns * 1e-9:.6f} s: cannot read the message "
                                 f"({one_line(exc)})") from None
        raise InputError(f"{self.path}: {topic}: no message at {log_time_ns * 1e-9:.6f} s (the bag changed since it was read?)")

    def close(self) -> None:
        with self._lock:
            if self._reader is not None:
                try:
                    self._reader.close()
                finally:
                    self._reader = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


@dataclass(frozen=True)
class BagFrame(RecordedFrame):
    """A frame whose image (and depth) are messages in a bag; ``image_path`` / ``depth_path`` name the bag."""

    source: Any = field(default=None, repr=False, compare=False)
    image_topic: str = ""
    image_key: tuple[int, int] = (0, 0)  # (log time ns, ordinal at that time)
    depth_topic: Optional[str] = None
    depth_key: Optional[tuple[int, int]] = None

    def _where(self, topic: Optional[str], key: Any) -> str:
        return f"{self.source.path}: {topic} message at {key[0] * 1e-9:.6f} s"

    def load_image(self) -> np.ndarray:
        msg, msgtype = self.source.message(self.image_topic, *self.image_key)
        return decode_image(msg, msgtype, self._where(self.image_topic, self.image_key))

    def load_depth_image(self) -> np.ndarray:
        """Depth is registered to the camera, so its matching image is the frame's own."""
        if self.depth_key is None:
            raise InputError(f"frame {self.index}: the recording has no image matching its depth")
        return self.load_image()

    def load_depth(self) -> Optional[np.ndarray]:
        if self.depth_key is None:
            return None
        msg, msgtype = self.source.message(self.depth_topic, *self.depth_key)
        return decode_depth(msg, msgtype, self._where(self.depth_topic, self.depth_key))
