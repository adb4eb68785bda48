"""Fly a suite's episodes (one Ray task each, or in this process) and stream them to episodes.jsonl.

One JSON line per finished episode: ``case``, ``family``, ``expect``, ``variant``, ``seed``,
``overrides`` (everything that made its config), ``outcome``, ``summary`` (the run summary, null
when the episode raised), ``failure`` (the one-line reason, or null), ``wall_s``, ``node``.
A line is written and fsynced as soon as its episode ends, so an interrupted suite keeps all of
them and ``--resume`` flies only the rest.

What the results folder survives (issue 24 N6 N8 N16 N20 N22):
- A row is written whole or not at all: one append, fsynced, with signals held off while it is
  written; a write that fails (disk full) is cut back to the rows before it, and the suite stops
  with one line naming the file. A torn last line (a process killed by SIGKILL) is ignored and cut
  off before the next row is appended.
- ``suite.json`` and the reports are written to a temporary name and renamed (complete or absent).
- One ``mononav bench`` at a time per folder: ``.bench.lock`` holds an exclusive ``flock`` and the
  holder's pid; a second one is refused naming that pid; the kernel drops the lock of a process
  that died, so a stale lock is simply taken over.
- Run folders (``--keep-runs``) are built from checked names and must lie inside ``DIR/runs``.
- SIGINT / SIGTERM / SIGHUP: episodes in flight are landed and saved (in this process through
  the run's signal guard; on Ray by cancelling their tasks, which the loop ends the safe way),
  the finished rows stay, and the command exits 130 / 143 / 129.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Optional

from ..atomic import write_text_atomic
from ..errors import ConfigError, InputError, MonoNavError
from ..hooks import hookimpl
from ..signals import RunInterrupted, SignalGuard
from .suite import Episode, Suite, is_safe_name

EPISODES_FILE = "episodes.jsonl"
MANIFEST_FILE = "suite.json"
LOCK_FILE = ".bench.lock"
# On an interruption, how long episodes in flight on Ray get to land and save before their
# workers are killed (a second signal kills them at once).
RAY_LANDING_GRACE_S = 60.0
_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                             getattr(signal, "SIGHUP", None)) if s is not None)


class BenchWriteError(MonoNavError):
    """The results folder cannot be written (disk full, permissions); exit status 1."""


def why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def is_timing_key(key: str) -> bool:
    """Summary fields that measure the machine, not the flight (``wall_time_s``, ``timings_ms``,
    ``plan_time_median_ms``, ...): left out when runs are compared."""
    return key.endswith("_ms") or "wall" in key


# Summary blocks that describe the run, not the flight (version, commit, date, command line).
NOT_FLIGHT_KEYS = frozenset({"provenance"})


def comparable(summary):
    """The summary without its timing fields (at any depth) and its provenance: equal for the
    same episode on any machine and worker count."""
    if isinstance(summary, dict):
        return {k: comparable(v) for k, v in summary.items() if not is_timing_key(str(k)) and k not in NOT_FLIGHT_KEYS}
    if isinstance(summary, list):
        return [comparable(v) for v in summary]
    return summary


def one_line(exc: BaseException) -> str:
    text = str(exc) if isinstance(exc, MonoNavError) else f"{type(exc).__name__}: {exc}"
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


def episode_task(episode: Episode, suite: Suite, run_root: Optional[Path]) -> dict:
    """Everything a worker needs, as plain data (it crosses process and machine boundaries)."""
    run_dir = None
    if run_root is not None:
        run_dir = str(episode_run_dir(Path(run_root), episode))
    return {
        "case": episode.case, "family": episode.family, "expect": episode.expect,
        "variant": episode.variant, "seed": episode.seed, "overrides": list(episode.overrides),
        "layers": [list(layer) for layer in episode.layers] or [list(episode.overrides)],
        "base": suite.base, "base_dir": str(suite.base_path.parent), "source": str(suite.source),
        "run_dir": run_dir,
    }


def episode_run_dir(run_root: Path, episode: Episode) -> Path:
    """``run_root/CASE/VARIANT/seed-N``; names that are not one path component are refused
    (the suite loader checks them too: this guards every other way an Episode is made)."""
    for what, name in (("case", episode.case), ("variant", episode.variant)):
        if not is_safe_name(name):
            raise ConfigError(f"{what} name {name!r}: expected one folder name of letters, digits and _.+- "
                              "(it names the episode's --keep-runs folder)")
    if isinstance(episode.seed, bool) or not isinstance(episode.seed, int) or episode.seed < 0:
        raise ConfigError(f"seed {episode.seed!r}: expected a non-negative integer")
    path = run_root / episode.case / episode.variant / f"seed-{episode.seed}"
    root = os.path.abspath(run_root)
    if os.path.commonpath([root, os.path.abspath(path)]) != root:  # cannot happen with safe names; kept as the rule
        raise ConfigError(f"{path}: outside the results folder {run_root}")
    return path


# The signal guard of this process while it flies episodes itself (``--workers 0``): the loop
# then lands and saves the episode in flight on SIGTERM / SIGHUP as ``mononav run`` does.
_local_signals = None


def run_episode(task: dict) -> dict:
    """Fly one episode; never raises for an episode's failure (it becomes an ``error`` row)."""
    from ..config import resolve_config
    from .suite import apply_layers
    from ..plugins import PluginRegistry
    from ..runner import execute_run

    row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
    t0 = time.perf_counter()
    summary, failure = None, None
    try:
        where = f"{task['source']}: case {task['case']!r}, variant {task['variant']!r}, seed {task['seed']}"
        registry = PluginRegistry()
        data = apply_layers(task["base"], task.get("layers") or [task["overrides"]], where)
        config = resolve_config(data, registry, source=where, config_dir=Path(task["base_dir"]))
        run_dir = Path(task["run_dir"]) if task.get("run_dir") else None
        extra = [SafePoints(_local_signals)] if isinstance(_local_signals, CancelGuard) else []
        summary, _ = execute_run(config, registry, run_dir, extra_plugins=extra, progress=False, signals=_local_signals)
        summary = json.loads(json.dumps(summary, default=str))  # plain JSON types, as written
        if summary.get("outcome") == "error":
            failure = summary.get("error") or "error"
    except Exception as exc:  # an episode's failure, reported; Ctrl-C passes
        failure = one_line(exc)
    row.update(
        outcome=summary["outcome"] if summary is not None else "error",
        summary=summary, failure=failure, wall_s=round(time.perf_counter() - t0, 3),
        node=None, pid=os.getpid(), run_dir=task.get("run_dir"),
    )
    return row


# How long a cancelled episode on Ray may take to reach its next safe point (the end of a step's
# or a frame's hooks) before the cancel interrupts it wherever it is (a plugin blocked in one call).
RAY_CANCEL_SAFE_POINT_S = 5.0


class CancelGuard(SignalGuard):
    """The signal guard of an episode in a Ray worker (24 N20). ``ray.cancel`` without force
    reaches the worker as SIGINT at whatever Python instruction runs; raised there it could
    cut a frame between its counters, frames.csv and its recording files, which then
    disagree. So the first cancel (or signal) is only noted, and the episode ends at its next
    safe point (:class:`SafePoints`: after a step's or a frame's hooks, every file written)
    the way any signal ends it: hover, land, save. If no safe point comes within
    ``safe_point_s`` (a plugin blocked in one call), or a second signal comes, it is raised
    where the episode is, as a plain guard does. While the ending runs, signals are deferred
    as by any guard."""

    def __init__(self, grace_s: float = 10.0, safe_point_s: float = RAY_CANCEL_SAFE_POINT_S):
        super().__init__(grace_s)
        self.safe_point_s = float(safe_point_s)
        self.pending: Optional[str] = None
        self._force = False
        self._safe_timer: Optional[threading.Timer] = None

    def _handler(self, signum, frame):
        if self._shield_depth > 0 or self._force or self._kick or self.pending is not None:
            return super()._handler(signum, frame)
        self.pending = signal.Signals(signum).name
        main = threading.main_thread().ident

        def force():
            if self.pending is None:
                return  # a safe point came first
            self._force = True
            try:
                signal.pthread_kill(main, signum)
            except (OSError, ValueError):
                pass

        self._safe_timer = threading.Timer(self.safe_point_s, force)
        self._safe_timer.daemon = True
        self._safe_timer.start()

    def at_safe_point(self) -> None:
        if self.pending is None or self._shield_depth > 0:
            return
        name, self.pending = self.pending, None
        if self._safe_timer is not None:
            self._safe_timer.cancel()
        self.received.append(name)
        raise RunInterrupted(name)

    def __exit__(self, *exc) -> None:
        if self._safe_timer is not None:
            self._safe_timer.cancel()
        self.pending = None
        super().__exit__(*exc)


class SafePoints:
    """Hook plugin of an episode on Ray: where a noted cancel ends the flight (``trylast``: after
    the recorder has written the step's row, or the frame's row and recording files)."""

    def __init__(self, guard):
        self.guard = guard

    @hookimpl(trylast=True)
    def mononav_step(self, run, record):
        self.guard.at_safe_point()

    @hookimpl(trylast=True)
    def mononav_frame_processed(self, run, record):
        self.guard.at_safe_point()


def _ray_episode(task: dict) -> dict:
    """One episode in a Ray worker, under a signal guard as ``mononav run``: a cancel or a signal
    (SIGINT / SIGTERM) ends its flight the safe way at its next step or frame (``CancelGuard``),
    and the landing is shielded from the next one."""
    import ray

    global _local_signals
    with CancelGuard() as guard:
        _local_signals = guard
        try:
            row = run_episode(task)
        finally:
            _local_signals = None
    row["node"] = ray.get_runtime_context().get_node_id()
    return row


ROW_TYPES = {"case": str, "variant": str, "seed": int}


def _check_row(row, path: Path, n: int) -> dict:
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
    return row


def read_rows(path: Path) -> list[dict]:
    """Rows of an episodes.jsonl; a torn last line (the process was killed mid-write) is ignored.
    A damaged file (not text, a line in the middle that is not a row) is one line naming the
    file and line."""
    path = Path(path)
    rows = []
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


def row_key(row: dict) -> tuple[str, str, int]:
    return (row["case"], row["variant"], int(row["seed"]))


OUTCOME_CLASSES = ("goal_reached", "stopped", "timeout", "collision", "error")
OUTCOME_SHORT = {"goal_reached": "goal", "stopped": "stop", "timeout": "timeout", "collision": "collision", "error": "error"}


class _Progress:
    """tqdm bar: done/total, ETA, the running count of every outcome class."""

    def __init__(self, total: int, initial_rows: list[dict], enabled: bool):
        self.counts = {"n": 0, **{k: 0 for k in OUTCOME_CLASSES}}
        for row in initial_rows:
            self._count(row)
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=len(initial_rows), unit="ep", dynamic_ncols=True, smoothing=0.1)
            self._postfix()

    def _count(self, row):
        self.counts["n"] += 1
        if row.get("outcome") in self.counts:
            self.counts[row["outcome"]] += 1

    def _postfix(self):
        self.bar.set_postfix_str(" ".join(f"{OUTCOME_SHORT[k]} {self.counts[k]}" for k in OUTCOME_CLASSES), refresh=False)

    def update(self, row):
        self._count(row)
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _manifest(suite: Suite, existing: Optional[dict]) -> dict:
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
    }


MANIFEST_TYPES = {"suite": (str, type(None)), "source": (str, type(None)), "base": (str, type(None)), "variants": list,
                  "variant_overrides": dict, "cases": dict, "episodes": list}


def read_manifest(path: Path) -> dict:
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


def _kind_name(kinds) -> str:
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    names = {str: "a string", list: "a list", dict: "an object", type(None): "null"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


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

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / LOCK_FILE
        self.fd: Optional[int] = None

    def _holder(self) -> Optional[int]:
        try:
            text = self.path.read_text().strip()
            return int(text.split()[0]) if text else None
        except (OSError, ValueError, IndexError):
            return None

    def _refuse(self, holder: Optional[int]):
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

    def __exit__(self, *exc) -> None:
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
    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        return kind is not None and issubclass(kind, OSError)


class _SignalsHeld:
    """SIGINT / SIGTERM / SIGHUP are noted, not acted on, while a row is written; the first one
    goes to the previous handler once the row is whole (a signal never tears a row). Handlers,
    not the signal mask: a process-directed signal reaches Python through any thread, and a
    mask would only hold it in this one."""

    def __enter__(self):
        import threading

        self.caught: list[int] = []
        self.previous: dict = {}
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

    def _note(self, signum, frame):
        self.caught.append(signum)

    def __exit__(self, *exc):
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

    def __init__(self, path: Path):
        self.path = Path(path)
        try:
            self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except IsADirectoryError:
            raise InputError(f"{self.path}: is a folder, expected the episodes file (JSON lines)") from None
        except OSError as exc:
            raise BenchWriteError(f"{self.path}: cannot open the episodes file ({why(exc)})") from None
        self.rows = 0
        try:
            self._mend_tail()
        except OSError as exc:
            os.close(self.fd)
            raise BenchWriteError(f"{self.path}: cannot mend its torn last line ({why(exc)})") from None

    def _mend_tail(self) -> None:
        """A last line without its newline: a complete row gets the newline; a torn one is cut off."""
        size = os.fstat(self.fd).st_size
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
            os.ftruncate(self.fd, cut)
        os.fsync(self.fd)

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            if n <= 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            view = view[n:]

    def append(self, row: dict, kept: int) -> None:
        data = (json.dumps(row) + "\n").encode("utf-8")
        with _SignalsHeld():
            start = os.fstat(self.fd).st_size
            try:
                self._write_all(data)
                os.fsync(self.fd)
            except BaseException as exc:
                with _suppress_os():
                    os.ftruncate(self.fd, start)  # the rows before it stay whole
                    os.fsync(self.fd)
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


def write_manifest(path: Path, manifest: dict) -> None:
    try:
        write_text_atomic(path, json.dumps(manifest, indent=1))
    except OSError as exc:
        raise BenchWriteError(f"{path}: cannot write the suite manifest ({why(exc)}); nothing was flown") from None


def run_suite(
    suite: Suite,
    out_dir: Path,
    workers: Optional[int] = None,
    address: Optional[str] = None,
    resume: bool = False,
    keep_runs: bool = False,
    progress: bool = True,
    signals=None,
    lock: bool = True,
    target=None,
) -> tuple[list[dict], bool]:
    """Fly every episode not yet recorded in ``out_dir``; returns (rows of this suite, interrupted).

    ``workers`` 0 flies in this process (no Ray: for debugging); otherwise a local Ray instance
    with that many CPUs (default all), or the cluster at ``address`` ("auto" or HOST:PORT; see
    :mod:`.cluster`). ``signals``: the command's SignalGuard (episodes flown in this process land
    on SIGTERM / SIGHUP; on Ray it takes the signals back from ``ray.init``). ``lock``: take the
    folder's lock (the command takes it itself, around the reports too)."""
    from . import cluster

    target = target if target is not None else cluster.resolve(workers, address)
    out_dir = claim_out_dir(out_dir)
    if lock:
        with OutLock(out_dir):
            return _run_locked(suite, out_dir, target, resume, keep_runs, progress, signals)
    return _run_locked(suite, out_dir, target, resume, keep_runs, progress, signals)


def _run_locked(suite, out_dir: Path, target, resume, keep_runs, progress, signals) -> tuple[list[dict], bool]:
    jsonl = out_dir / EPISODES_FILE
    old = read_rows(jsonl)
    if old and not resume:
        raise ConfigError(f"{jsonl}: already holds {len(old)} episodes; pass --resume to finish the suite, or another --out")
    wanted = {e.key: e for e in suite.episodes}
    done = {}
    for row in old:
        key = row_key(row)
        ep = wanted.get(key)
        if ep is not None and list(ep.overrides) != list(row.get("overrides", [])):
            raise ConfigError(f"{jsonl}: episode {key} was flown with other overrides than {suite.source} gives now; use another --out")
        done[key] = row
    manifest_path = out_dir / MANIFEST_FILE
    existing = read_manifest(manifest_path) if resume else None
    run_root = out_dir / "runs" if keep_runs else None
    todo = [e for e in suite.episodes if e.key not in done]
    tasks = [episode_task(e, suite, run_root) for e in todo]
    mine = [done[k] for k in wanted if k in done]
    ray = None
    interrupted = False
    try:
        if tasks and target.kind != "process":
            ray = _connect(target, signals)
        write_manifest(manifest_path, _manifest(suite, existing))
        log = RowLog(jsonl)
    except KeyboardInterrupt:
        if ray is not None:
            ray.shutdown()
        return mine, True
    except BaseException:
        if ray is not None:
            ray.shutdown()
        raise
    bar = _Progress(len(suite.episodes), mine, progress)

    def record(row, stopping: bool = False):
        if row.get("outcome") == "interrupted":
            # A signal reached the episode (Ctrl-C, SIGTERM): it landed and is no result; the suite stops here.
            if stopping:
                return
            raise KeyboardInterrupt
        log.append(row, kept=len(mine))
        mine.append(row)
        bar.update(row)
        if not stopping and signals is not None and signals.received:
            # A signal was deferred while the episode landed and saved: it counts, and ends the suite now.
            from ..signals import RunInterrupted

            raise RunInterrupted(signals.first_signal)

    global _local_signals
    try:
        if target.kind == "process":
            _local_signals = signals
            for task in tasks:
                record(run_episode(task))
        elif tasks:
            _run_on_ray(ray, tasks, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        _local_signals = None
        bar.close()
        log.close()
        if ray is not None:
            with _suppress_any():
                ray.shutdown()
    return mine, interrupted


class _suppress_any:
    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        return kind is not None and issubclass(kind, Exception)


def _connect(target, signals):
    from . import cluster

    for note in target.notes:
        print(note, file=sys.stderr)
    ray = cluster.init(target)
    if signals is not None and getattr(signals, "active", False):
        # ray.init installs its own SIGTERM handler (sys.exit) over ours, and its native failure
        # handler prints a stack dump on SIGTERM: take the signals back.
        signals.__exit__(None, None, None)
        signals.__enter__()
    try:
        print(cluster.describe_connected(ray, target), file=sys.stderr)
    except Exception:
        pass
    return ray


RAY_EPISODES_PER_WORKER = 8


def _failed_row(task: dict, exc: BaseException) -> dict:
    row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
    row.update(outcome="error", summary=None, failure=f"worker failed: {one_line(exc)}",
               wall_s=None, node=None, pid=None, run_dir=task.get("run_dir"))
    return row


def _run_on_ray(ray, tasks: list[dict], record) -> None:
    # SPREAD: episodes go to every node of a cluster; no retries: a crash is an error row.
    # max_calls: a worker process is replaced after that many episodes. Measured 2026-12-20:
    # inside Ray workers, rrtstar episodes grew the worker by ~0.35 GB each (7 GB after ~20 on
    # a 24 GB machine, then Ray's OOM killer ended one as an error row); the same episodes in
    # one plain process did not grow. The cause is not found; recycling bounds the memory
    # for one worker start per RAY_EPISODES_PER_WORKER episodes.
    remote = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD",
                        max_calls=RAY_EPISODES_PER_WORKER)(_ray_episode)
    capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = list(tasks)
    pending: dict = {}
    try:
        while queue or pending:
            # A bounded window (2 per CPU) keeps a 10,000-episode sweep's bookkeeping small.
            while queue and len(pending) < 2 * capacity:
                task = queue.pop(0)
                pending[remote.remote(task)] = task
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                task = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # the worker died (killed, out of memory): an error row
                    row = _failed_row(task, exc)
                record(row)
    except KeyboardInterrupt:
        _land_in_flight(ray, pending, record)
        raise


def _land_in_flight(ray, pending: dict, record) -> None:
    """Interrupted: each running episode is ended the safe way (hover, land, save) by its loop:
    ``ray.cancel`` without force raises KeyboardInterrupt (RunInterrupted, under the worker's
    signal guard) in its worker at the next Python instruction. Episodes that finish within
    ``RAY_LANDING_GRACE_S`` and are real results are still recorded; the rest are then killed. A
    second signal kills them at once. Limit: a plugin blocked inside one call (a hung sleep or
    socket read) is not interrupted by the cancel and is killed after the grace period."""
    if not pending:
        return
    refs = list(pending)
    print(f"mononav: landing the {len(refs)} episode(s) in flight (at most {RAY_LANDING_GRACE_S:g} s; signal again "
          "to stop them at once)", file=sys.stderr)
    for ref in refs:
        with _suppress_any():
            ray.cancel(ref, force=False)
    try:
        deadline = time.monotonic() + RAY_LANDING_GRACE_S
        left = refs
        while left and time.monotonic() < deadline:
            ready, left = ray.wait(left, num_returns=len(left), timeout=min(1.0, max(0.0, deadline - time.monotonic())))
            for ref in ready:
                try:
                    row = ray.get(ref)
                except Exception:
                    continue  # cancelled before it ran, or ended by the cancel: no result
                with _suppress_any():
                    record(row, stopping=True)
    except KeyboardInterrupt:
        pass
    finally:
        for ref in refs:
            with _suppress_any():
                ray.cancel(ref, force=True)
