"""The results folder of ``mononav bench``: ``episodes.jsonl`` (one whole row a finished
episode), ``suite.json`` (the manifest) and ``.bench.lock`` (one bench per folder).

What it survives (issue 24 N6 N16 N22), see :mod:`mononav_core.bench.execute`: a row is written
whole or not at all (one append, fsynced, signals held off while it is written, cut back when the
write fails); a torn last line is ignored and cut off before the next append; ``suite.json`` is
written to a temporary name and renamed; a damaged file is one line naming the file (and line).
"""

from __future__ import annotations

import errno
import json
import os
import signal
from pathlib import Path
from types import FrameType, TracebackType
from typing import TYPE_CHECKING, Any, Callable, Literal, NoReturn, Optional, Union, cast

from ..atomic import write_text_atomic
from ..episode.provenance import data_hash, provenance_for
from ..errors import ConfigError, InputError, MonoNavError
from .suite import Suite

if TYPE_CHECKING:  # the row types live with the code that makes the rows (execute imports this module)
    from .execute import EpisodeRow, JsonObject

EPISODES_FILE = "episodes.jsonl"
MANIFEST_FILE = "suite.json"
LOCK_FILE = ".bench.lock"
_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                             getattr(signal, "SIGHUP", None)) if s is not None)


class BenchWriteError(MonoNavError):
    """The results folder cannot be written (disk full, permissions); exit status 1."""


def why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


ROW_TYPES: dict[str, type] = {"case": str, "variant": str, "seed": int}


def _check_row(row: object, path: Path, n: int) -> EpisodeRow:
    where = f"{path}:{n}"
    if not isinstance(row, dict) or not {"case", "variant", "seed"} <= set(row):
        raise InputError(f"{where}: not an episode row (expected a JSON object with case, variant, seed, summary)")
    for key, kind in ROW_TYPES.items():
        value = row[key]
        if isinstance(value, bool) or not isinstance(value, kind):
            raise InputError(f"{where}: {key}: expected {'an integer' if kind is int else 'a string'}, got {value!r:.60}")
    if row.get("summary") is not None and not isinstance(row["summary"], dict):
        raise InputError(f"{where}: summary: expected a JSON object or null, got {type(row['summary']).__name__}")
    if row.get("outcome") is not None and not isinstance(row["outcome"], str):
        raise InputError(f"{where}: outcome: expected a string, got {row['outcome']!r:.60}")
    return cast("EpisodeRow", row)  # its key, summary and outcome checked above


def read_rows(path: Path) -> list[EpisodeRow]:
    """Rows of an episodes.jsonl; a torn last line (the process was killed mid-write) is ignored.
    A damaged file (not text, a line in the middle that is not a row) is one line naming the
    file and line."""
    path = Path(path)
    rows: list[EpisodeRow] = []
    if not path.exists():
        return rows
    try:
        with open(path, "rb") as f:
            data = f.read()
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected the episodes file (JSON lines)") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the episodes file ({why(exc)})") from None
    lines = data.split(b"\n")
    torn = lines.pop()  # b"" after a final newline; otherwise a line whose writing never ended
    for n, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        try:
            row = json.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}:{n}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); "
                             "expected one JSON episode row a line") from None
        except (json.JSONDecodeError, RecursionError) as exc:
            detail = exc.msg if isinstance(exc, json.JSONDecodeError) else "nested too deeply"
            raise InputError(f"{path}:{n}: not a JSON episode row ({detail}); "
                             "the file is damaged: delete that line to keep the others") from None
        rows.append(_check_row(row, path, n))
    if torn.strip():
        try:  # a complete row that only lacks its newline is still a row
            rows.append(_check_row(json.loads(torn.decode("utf-8")), path, len(lines) + 1))
        except (ValueError, RecursionError, InputError):
            pass
    return rows


def row_key(row: EpisodeRow) -> tuple[str, str, int]:
    return (row["case"], row["variant"], int(row["seed"]))


def suite_config_hash(suite: Suite) -> str:
    """The suite's config hash: the base config and every episode's override layers, which make
    each episode's config (each row's summary.provenance has that episode's resolved hash)."""
    episodes = [[e.case, e.variant, e.seed, [list(layer) for layer in (e.layers or (e.overrides,))]]
                for e in suite.episodes]
    return data_hash({"base": suite.base, "base_path": str(suite.base_path), "episodes": episodes})


def _provenance_entries(suite: Suite, existing: Optional[dict[str, Any]]) -> dict[str, Any]:
    """``provenance``: this invocation's block; ``earlier_provenance``: those of the runs it
    resumes (oldest first), so a suite flown across commits says so."""
    earlier: list[Any] = list((existing or {}).get("earlier_provenance", []))
    if existing and isinstance(existing.get("provenance"), dict):
        earlier.append(existing["provenance"])
    entries: dict[str, Any] = {"provenance": provenance_for(suite_config_hash(suite))}
    if earlier:
        entries["earlier_provenance"] = earlier
    return entries


def _manifest(suite: Suite, existing: Optional[JsonObject]) -> JsonObject:
    planned = {json.dumps([e.case, e.variant, e.seed]) for e in suite.episodes}
    cases = {e.case: {"family": e.family, "expect": e.expect} for e in suite.episodes}
    if existing:
        planned |= {json.dumps(k) for k in existing.get("episodes", [])}
        cases = {**existing.get("cases", {}), **cases}
        order = existing.get("variants", []) + [v for v in suite.variants if v not in existing.get("variants", [])]
        sets = {**existing.get("variant_overrides", {}), **{k: list(v) for k, v in suite.variant_sets.items()}}
    else:
        order = list(suite.variants)
        sets = {k: list(v) for k, v in suite.variant_sets.items()}
    return {
        "suite": suite.name, "source": str(suite.source), "base": str(suite.base_path),
        "variants": order, "variant_overrides": sets, "cases": cases,
        "episodes": sorted(json.loads(k) for k in planned),
        **_provenance_entries(suite, existing),
    }


MANIFEST_TYPES: dict[str, Union[type, tuple[type, ...]]] = {
    "suite": (str, type(None)), "source": (str, type(None)), "base": (str, type(None)), "variants": list,
    "variant_overrides": dict, "cases": dict, "episodes": list, "provenance": dict, "earlier_provenance": list}


def read_manifest(path: Path) -> JsonObject:
    """suite.json (``{}`` when absent); a damaged one is one line naming it."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        text = path.read_text(encoding="utf-8")
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected the suite manifest (JSON)") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the suite manifest ({why(exc)})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                         "expected the suite manifest `mononav bench` writes") from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        detail = f"{exc.msg} at line {exc.lineno}" if isinstance(exc, json.JSONDecodeError) else "nested too deeply"
        raise InputError(f"{path}: not JSON ({detail}); delete it to have `mononav bench --resume` write it again") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object (the suite manifest), got {type(data).__name__}")
    for key, kinds in MANIFEST_TYPES.items():
        if key in data and not isinstance(data[key], kinds):
            raise InputError(f"{path}: {key}: expected {_kind_name(kinds)}, got {type(data[key]).__name__}")
    bad = next((e for e in data.get("episodes", []) if not (isinstance(e, list) and len(e) == 3)), None)
    if bad is not None:
        raise InputError(f"{path}: episodes: expected [case, variant, seed] triples, got {bad!r:.60}")
    return data


def _kind_name(kinds: Union[type, tuple[type, ...]]) -> str:
    names = {str: "a string", list: "a list", dict: "an object", type(None): "null"}
    return " or ".join(names.get(k, k.__name__) for k in (kinds if isinstance(kinds, tuple) else (kinds,)))


def claim_out_dir(out_dir: Path) -> Path:
    """Create the results folder; a file there, or a folder that cannot be made, is one line."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a folder; expected a results folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"--out {out_dir}: cannot create the results folder (a part of the path is a file)") from None
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot create the results folder ({why(exc)})") from None
    return out_dir


class OutLock:
    """One ``mononav bench`` per results folder: an exclusive ``flock`` on ``DIR/.bench.lock``,
    which holds the holder's pid. The kernel releases the lock when its holder dies however it
    dies, so a lock file left by a dead process is taken over; where ``flock`` is not supported
    the pid in the file decides (alive: refused; dead: taken over)."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / LOCK_FILE
        self.fd: Optional[int] = None

    def _holder(self) -> Optional[int]:
        try:
            text = self.path.read_text().strip()
            return int(text.split()[0]) if text else None
        except (OSError, ValueError, IndexError):
            return None

    def _refuse(self, holder: Optional[int]) -> NoReturn:
        who = f"pid {holder}" if holder else "a process whose pid it does not say"
        raise ConfigError(f"{self.out_dir}: in use by another `mononav bench` ({who}, see {self.path}); "
                          "wait for it to end or choose another --out")

    def __enter__(self) -> "OutLock":
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except IsADirectoryError:
            raise InputError(f"{self.path}: is a folder; expected the results folder's lock file (remove it)") from None
        except OSError as exc:
            raise InputError(f"{self.path}: cannot create the results folder's lock ({why(exc)}); "
                             "--out must be a writable folder") from None
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self._refuse(self._holder())
            except OSError as exc:
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise InputError(f"{self.path}: cannot lock the results folder ({why(exc)})") from None
                holder = self._holder()  # no flock here (some network file systems): trust a live pid
                if holder and holder != os.getpid() and _pid_alive(holder):
                    self._refuse(holder)
            try:
                os.ftruncate(fd, 0)
                data = f"{os.getpid()}\n".encode()
                if os.pwrite(fd, data, 0) != len(data):
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                os.fsync(fd)
            except OSError as exc:
                raise BenchWriteError(f"{self.path}: cannot write the results folder's lock ({why(exc)}); "
                                      "nothing was flown") from None
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            with _suppress_os():
                os.ftruncate(self.fd, 0)  # no pid left behind; the file stays (unlinking races a waiting locker)
            os.close(self.fd)  # releases the flock
            self.fd = None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _suppress_os:
    def __enter__(self) -> _suppress_os:
        return self

    def __exit__(self, kind: Optional[type[BaseException]], exc: Optional[BaseException],
                 tb: Optional[TracebackType]) -> bool:
        return kind is not None and issubclass(kind, OSError)


# What signal.getsignal returns: a Python handler, SIG_DFL / SIG_IGN, or None (set outside Python).
_Handler = Union[Callable[[int, Optional[FrameType]], Any], int, signal.Handlers, None]


class _SignalsHeld:
    """SIGINT / SIGTERM / SIGHUP are noted, not acted on, while a row is written; the first one
    goes to the previous handler once the row is whole (a signal never tears a row). Handlers,
    not the signal mask: a process-directed signal reaches Python through any thread, and a
    mask would only hold it in this one."""

    def __enter__(self) -> _SignalsHeld:
        import threading

        self.caught: list[int] = []
        self.previous: dict[int, _Handler] = {}
        if threading.current_thread() is threading.main_thread():
            for s in _SIGNALS:
                current = signal.getsignal(s)
                if current is None:  # a handler installed outside Python: leave it alone
                    continue
                with _suppress_os():
                    try:
                        self.previous[s] = signal.signal(s, self._note)
                    except ValueError:
                        pass
        return self

    def _note(self, signum: int, frame: Optional[FrameType]) -> None:
        self.caught.append(signum)

    def __exit__(self, *exc: object) -> Literal[False]:
        for s, handler in self.previous.items():
            with _suppress_os():
                signal.signal(s, handler)
        if self.caught:
            signum = self.caught[0]
            handler = self.previous.get(signum)
            if callable(handler):
                handler(signum, None)  # e.g. the SignalGuard's: raises RunInterrupted now
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)
        return False


class RowLog:
    """episodes.jsonl, appended one whole row at a time: written, fsynced, or cut back."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except IsADirectoryError:
            raise InputError(f"{self.path}: is a folder, expected the episodes file (JSON lines)") from None
        except OSError as exc:
            raise BenchWriteError(f"{self.path}: cannot open the episodes file ({why(exc)})") from None
        self.fd: Optional[int] = fd  # None once closed
        self.rows = 0
        try:
            self._mend_tail()
        except OSError as exc:
            os.close(fd)
            raise BenchWriteError(f"{self.path}: cannot mend its torn last line ({why(exc)})") from None

    def _mend_tail(self) -> None:
        """A last line without its newline: a complete row gets the newline; a torn one is cut off."""
        fd = self._open_fd()
        size = os.fstat(fd).st_size
        if size == 0:
            return
        with open(self.path, "rb") as f:
            f.seek(size - 1)
            if f.read(1) == b"\n":
                return
            tail, start = b"", size
            while start > 0 and b"\n" not in tail:  # back to the last newline, a block at a time
                start = max(0, start - 65536)
                f.seek(start)
                tail = f.read(size - start)
        cut = start + tail.rfind(b"\n") + 1
        try:
            complete = isinstance(json.loads(tail[cut - start:].decode("utf-8")), dict)
        except (ValueError, RecursionError):
            complete = False
        if complete:
            self._write_all(b"\n")
        else:
            os.ftruncate(fd, cut)
        os.fsync(fd)

    def _open_fd(self) -> int:
        if self.fd is None:
            raise ValueError(f"{self.path}: the episodes file is closed")
        return self.fd

    def _write_all(self, data: bytes) -> None:
        fd = self._open_fd()
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            if n <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            view = view[n:]

    def append(self, row: EpisodeRow, kept: int) -> None:
        data = (json.dumps(row) + "\n").encode("utf-8")
        fd = self._open_fd()
        with _SignalsHeld():
            start = os.fstat(fd).st_size
            try:
                self._write_all(data)
                os.fsync(fd)
            except BaseException as exc:
                with _suppress_os():
                    os.ftruncate(fd, start)  # the rows before it stay whole
                    os.fsync(fd)
                if not isinstance(exc, OSError):
                    raise
                key = f"{row.get('case')}/{row.get('variant')}/seed {row.get('seed')}"
                raise BenchWriteError(f"{self.path}: cannot record episode {key} ({why(exc)}); the {kept} episodes "
                                      "before it are kept: make room and finish with --resume") from None
        self.rows += 1

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def write_manifest(path: Path, manifest: JsonObject) -> None:
    try:
        write_text_atomic(path, json.dumps(manifest, indent=1))
    except OSError as exc:
        raise BenchWriteError(f"{path}: cannot write the suite manifest ({why(exc)}); nothing was flown") from None
