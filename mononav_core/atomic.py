"""Files that are either complete or absent: write to a temporary name beside the target, fsync
it, then rename (a rename within one folder is atomic on POSIX), so a full disk, a crash or a
signal never leaves a torn file under the real name. On any failure the temporary file is
removed and the error names the real file.

This is the one write path for every artefact of every command (issue 24 N5 item 3): run folders,
maps and their PLYs, reports, replay videos, the viewer's ``.rrd``, MCAP exports. Writers that
stream into a file for a long time (a video encoder, Rerun's file sink) use :class:`AtomicFile`:
they write the temporary path, and ``commit()`` checks and renames it at the end.

``durable``: fsync the file before the rename (default). The per-frame files of a recording pass
``durable=False``: tens a second, each fsync costing ~10 ms on this project's machines, and a
frame is complete or absent either way (the rename); an artefact is fsynced, so a write error the
kernel reports only at writeback (a quota, a network file system) still fails the write.
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path
from typing import Callable, Iterator, Optional, Union

__all__ = ["atomic_path", "write_bytes_atomic", "write_text_atomic", "write_with_atomic", "temp_path_for",
           "AtomicFile", "fsync_file"]

# Where a file goes (the callers pass str or Path; os.open and Path() accept both).
PathArg = Union[str, os.PathLike[str]]


def _tmp_name(path: Path) -> Path:
    # Hidden, per process, and keeping the suffix (writers such as matplotlib pick the format by it).
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def temp_path_for(path: PathArg) -> Path:
    """The temporary name :func:`atomic_path` writes ``path`` through (hidden, beside it, with
    the pid and the suffix: ``.flight.1234.tmp.rrd``); the test suites look for ``.*.tmp*``."""
    return _tmp_name(Path(path))


def fsync_file(path: PathArg) -> None:
    """Flush ``path``'s data to the disk (a write error reported only now raises OSError)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _name_the_file(exc: BaseException, path: Path) -> None:
    if isinstance(exc, OSError) and (exc.filename is None or ".tmp" in os.path.basename(str(exc.filename))):
        exc.filename = str(path)  # a failed write() names no file, or the temporary one: name the real one


@contextlib.contextmanager
def atomic_path(path: PathArg, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write ``path`` through; fsynced (``durable``) and renamed over
    ``path`` on success, removed on any failure (the exception goes on, naming ``path``)."""
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        if durable:
            fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        _name_the_file(exc, path)
        raise


def write_bytes_atomic(path: PathArg, data: bytes, durable: bool = True) -> Path:
    with atomic_path(path, durable) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def write_text_atomic(path: PathArg, text: str, durable: bool = True) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"), durable)


def write_with_atomic(path: PathArg, writer: Callable[[Path], object], durable: bool = True) -> Path:
    """``writer(tmp_path)`` writes the file; it appears under ``path`` only when complete."""
    with atomic_path(path, durable) as tmp:
        writer(tmp)
    return Path(path)


class AtomicFile:
    """A file a long-running writer streams into (a video encoder, Rerun's file sink): it writes
    :attr:`tmp`; :meth:`commit` checks it (``check(tmp)`` raises OSError or returns a reason it is
    not whole), fsyncs and renames it to :attr:`path`; :meth:`discard` removes it. Either way
    nothing torn is ever found under :attr:`path`."""

    def __init__(self, path: PathArg, durable: bool = True) -> None:
        self.path = Path(path)
        self.tmp = _tmp_name(self.path)
        self.durable = durable
        self.done = False

    def commit(self, check: Optional[Callable[[Path], Optional[str]]] = None) -> Path:
        if self.done:
            return self.path
        try:
            if not self.tmp.exists():
                raise OSError(errno.ENOENT, "the writer left no file", str(self.path))
            reason = check(self.tmp) if check is not None else None
            if reason:
                raise OSError(errno.EIO, f"incomplete ({reason})", str(self.path))
            if self.durable:
                fsync_file(self.tmp)
            os.replace(self.tmp, self.path)
        except BaseException as exc:
            self.discard()
            _name_the_file(exc, self.path)
            raise
        self.done = True
        return self.path

    def discard(self) -> None:
        self.done = True
        with contextlib.suppress(OSError):
            self.tmp.unlink()
