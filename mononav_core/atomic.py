"""Files that are either complete or absent: write to a temporary name beside the target, then
rename (a rename within one folder is atomic on POSIX), so a full disk, a crash or a signal
never leaves a torn file under the real name.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Callable, Iterator

__all__ = ["atomic_path", "write_bytes_atomic", "write_text_atomic", "write_with_atomic"]


def _tmp_name(path: Path) -> Path:
    # Hidden, per process, and keeping the suffix (writers such as matplotlib pick the format by it).
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Yield a temporary path to write ``path`` through; renamed over ``path`` on success,
    removed on any failure (the exception goes on)."""
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)  # a failed write() names no file: name the one being written
        raise


def write_bytes_atomic(path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def write_text_atomic(path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_with_atomic(path, writer: Callable[[Path], object]) -> Path:
    """``writer(tmp_path)`` writes the file; it appears under ``path`` only when complete."""
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)
