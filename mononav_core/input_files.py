"""Reading input files safely (dataset files, calibration files): regular files only, of a bounded size.

A dataset file may be a symlink to anything. ``/dev/zero`` would be read until memory runs out,
a named pipe (FIFO) blocks for ever on open, and a symlink to another file of the system
(``/etc/passwd``) must not have its contents copied into an error message. So every file a
reader opens is first checked to be a regular file (symlinks are followed: a dataset linked
from elsewhere still reads) no larger than a bound per kind of file, and parse errors describe
what was found without quoting it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Optional

from .errors import InputError

__all__ = ["MiB", "MAX_IMAGE_BYTES", "MAX_LIST_BYTES", "MAX_POSE_FILE_BYTES", "MAX_JSON_BYTES", "MAX_DEPTH_BYTES",
           "file_problem", "read_regular_bytes", "read_regular_text"]

MiB = 1024 * 1024
MAX_IMAGE_BYTES = 256 * MiB  # an 8K colour JPEG/PNG is well under 100 MiB
MAX_DEPTH_BYTES = 256 * MiB  # a 4096 x 4096 uint16 depth .npy is 32 MiB
MAX_LIST_BYTES = 256 * MiB  # rgb.txt, groundtruth.txt, timestamps: hours of 100 Hz lines
MAX_POSE_FILE_BYTES = 64 * 1024  # a 4x4 pose written with 18 digits is ~ 400 bytes
MAX_JSON_BYTES = 1 * MiB  # intrinsics.json


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _size(n: int) -> str:
    return f"{n / MiB:.1f} MiB" if n >= MiB else f"{n} bytes"


def file_problem(path: str | os.PathLike[str], max_bytes: int) -> Optional[str]:
    """Why ``path`` must not be read (without the path), or None: missing, not a regular file
    (after following symlinks), or larger than ``max_bytes``. Nothing is opened."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "is a symlink to nothing" if os.path.islink(path) else "missing"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or type(exc).__name__})"
    if not stat.S_ISREG(st.st_mode):
        kind = _kind(st.st_mode)
        return f"is {kind}, not a regular file" if kind != "not a regular file" else "is not a regular file"
    if st.st_size > max_bytes:
        return f"is {_size(st.st_size)}, more than the {_size(max_bytes)} such a file may hold"
    return None


def read_regular_bytes(path: str | os.PathLike[str], what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; InputError ``"<path>: <what> ..."``
    otherwise. ``Path.read_bytes`` does the reading (a file that grew past the bound since the
    check is refused after it)."""
    path = Path(path)
    problem = file_problem(path, max_bytes)
    if problem is not None:
        raise InputError(f"{path}: {what} {problem}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: {what} missing") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what.removesuffix(' file')} ({exc.strerror or type(exc).__name__})") from None
    if len(data) > max_bytes:
        raise InputError(f"{path}: {what} is more than the {_size(max_bytes)} such a file may hold")
    return data


def read_regular_text(path: str | os.PathLike[str], what: str, max_bytes: int) -> str:
    """:func:`read_regular_bytes` decoded as UTF-8 (UnicodeDecodeError passes to the caller,
    which knows what the file should have held)."""
    return read_regular_bytes(path, what, max_bytes).decode("utf-8")
