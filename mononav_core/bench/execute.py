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
  the run's signal guard; on Ray through a stop flag the episodes poll, on which the loop ends
  them the safe way; those not landed within the grace period are then cancelled),
  the finished rows stay, and the command exits 130 / 143 / 129.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Optional, TypedDict

from ..errors import ConfigError
from ..errors import first_line as one_line
from .suite import Episode, Suite, is_safe_name
# The results folder (rows, manifest, lock) and the flying on Ray live in their own modules
# (issue 25 item 1); their names stay importable from here, as they always were.
from .ray_flight import (  # noqa: F401
    RAY_CANCEL_SAFE_POINT_S, CancelGuard, SafePoints, RAY_EPISODES_PER_WORKER, RAY_LANDING_GRACE_S, _connect, _failed_row, _land_in_flight, _run_on_ray, _suppress_any,
    StopWatcher, ray_flag_poll,
)
from .results import (  # noqa: F401
    EPISODES_FILE, LOCK_FILE, MANIFEST_FILE, MANIFEST_TYPES, ROW_TYPES, _SIGNALS, BenchWriteError, OutLock, RowLog,
    _check_row, _kind_name, _manifest, _pid_alive, _SignalsHeld, _suppress_os, claim_out_dir, read_manifest, read_rows,
    row_key, why, write_manifest,
)

if TYPE_CHECKING:
    from tqdm import tqdm

    from ..signals import SignalGuard
    from .cluster import Target

__all__ = [
    "JsonObject", "EpisodeRow", "EpisodeTask", "is_timing_key", "NOT_FLIGHT_KEYS", "comparable", "one_line",
    "episode_task", "episode_run_dir", "run_episode", "OUTCOME_CLASSES", "OUTCOME_SHORT", "run_suite",
    # from ray_flight and results, importable from here as they always were
    "RAY_CANCEL_SAFE_POINT_S", "CancelGuard", "SafePoints", "RAY_EPISODES_PER_WORKER", "RAY_LANDING_GRACE_S",
    "EPISODES_FILE", "LOCK_FILE", "MANIFEST_FILE", "MANIFEST_TYPES", "ROW_TYPES", "BenchWriteError", "OutLock", "RowLog",
    "claim_out_dir", "read_manifest", "read_rows", "row_key", "why", "write_manifest",
]


def is_timing_key(key: str) -> bool:
    """Summary fields that measure the machine, not the flight (``wall_time_s``, ``timings_ms``,
    ``plan_time_median_ms``, ...): left out when runs are compared."""
    return key.endswith("_ms") or "wall" in key


# Summary blocks that describe the run, not the flight (version, commit, date, command line).
NOT_FLIGHT_KEYS = frozenset({"provenance"})


def comparable(summary: object) -> object:
    """The summary without its timing fields (at any depth) and its provenance: equal for the
    same episode on any machine and worker count."""
    if isinstance(summary, dict):
        return {k: comparable(v) for k, v in summary.items() if not is_timing_key(str(k)) and k not in NOT_FLIGHT_KEYS}
    if isinstance(summary, list):
        return [comparable(v) for v in summary]
    return summary


# A JSON object as json.loads gives it: a run summary, the manifest, a report.
JsonObject = dict[str, Any]


class _EpisodeKey(TypedDict):
    case: str
    variant: str
    seed: int


class EpisodeRow(_EpisodeKey, total=False):
    """One line of episodes.jsonl (see the module doc). A row read back has its key (checked
    by results.read_rows); the rest is as its writer wrote it (older files lack newer fields)."""

    family: str
    expect: str
    overrides: list[str]
    outcome: str
    summary: Optional[JsonObject]  # null when the episode raised
    failure: Optional[str]
    wall_s: Optional[float]
    node: Optional[str]
    pid: Optional[int]
    run_dir: Optional[str]


class EpisodeTask(TypedDict):
    """Everything a worker needs to fly one episode (see :func:`episode_task`)."""

    case: str
    family: str
    expect: str
    variant: str
    seed: int
    overrides: list[str]
    layers: list[list[str]]  # the overrides in their layers (Episode.layers)
    base: JsonObject  # the base config
    base_dir: str
    source: str  # the suite file
    run_dir: Optional[str]  # its --keep-runs folder


def episode_task(episode: Episode, suite: Suite, run_root: Optional[Path]) -> EpisodeTask:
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
_local_signals: Optional[SignalGuard] = None


def run_episode(task: EpisodeTask) -> EpisodeRow:
    """Fly one episode; never raises for an episode's failure (it becomes an ``error`` row)."""
    from ..config import resolve_config
    from .suite import apply_layers
    from ..plugins import PluginRegistry
    from ..runner import execute_run

    t0 = time.perf_counter()
    summary: Optional[JsonObject] = None
    failure: Optional[str] = None
    try:
        where = f"{task['source']}: case {task['case']!r}, variant {task['variant']!r}, seed {task['seed']}"
        registry = PluginRegistry()
        data = apply_layers(task["base"], task.get("layers") or [task["overrides"]], where)
        config = resolve_config(data, registry, source=where, config_dir=Path(task["base_dir"]))
        run_dir_name = task.get("run_dir")
        run_dir = Path(run_dir_name) if run_dir_name else None
        extra = [SafePoints(_local_signals)] if isinstance(_local_signals, CancelGuard) else []
        summary, _ = execute_run(config, registry, run_dir, extra_plugins=extra, progress=False, signals=_local_signals)
        summary = json.loads(json.dumps(summary, default=str))  # plain JSON types, as written
        if summary.get("outcome") == "error":
            failure = summary.get("error") or "error"
    except Exception as exc:  # an episode's failure, reported; Ctrl-C passes
        failure = one_line(exc)
    return {
        "case": task["case"], "family": task["family"], "expect": task["expect"], "variant": task["variant"],
        "seed": task["seed"], "overrides": task["overrides"],
        "outcome": summary["outcome"] if summary is not None else "error",
        "summary": summary, "failure": failure, "wall_s": round(time.perf_counter() - t0, 3),
        "node": None, "pid": os.getpid(), "run_dir": task.get("run_dir"),
    }


def _ray_episode(task: EpisodeTask, stop_flag: Any = None) -> EpisodeRow:
    """One episode in a Ray worker, under a signal guard as ``mononav run``: the driver's stop
    flag (``stop_flag``, a :class:`StopFlag` actor handle, watched by a :class:`StopWatcher`
    thread) or a signal (SIGINT / SIGTERM) ends its flight the safe way at its next step or
    frame (``CancelGuard``), and the landing is shielded from the next one."""
    import ray

    global _local_signals
    with CancelGuard() as guard:
        _local_signals = guard
        try:
            watcher = StopWatcher(guard, ray_flag_poll(stop_flag)) if stop_flag is not None else None
            with watcher if watcher is not None else contextlib.nullcontext():
                row = run_episode(task)
        finally:
            _local_signals = None
    row["node"] = ray.get_runtime_context().get_node_id()
    return row


OUTCOME_CLASSES = ("goal_reached", "stopped", "timeout", "collision", "error")
OUTCOME_SHORT = {"goal_reached": "goal", "stopped": "stop", "timeout": "timeout", "collision": "collision", "error": "error"}


class _Progress:
    """tqdm bar: done/total, ETA, the running count of every outcome class."""

    def __init__(self, total: int, initial_rows: list[EpisodeRow], enabled: bool) -> None:
        self.counts = {"n": 0, **{k: 0 for k in OUTCOME_CLASSES}}
        for row in initial_rows:
            self._count(row)
        self.bar: Optional[tqdm[Any]] = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=len(initial_rows), unit="ep", dynamic_ncols=True, smoothing=0.1)
            self._postfix(self.bar)

    def _count(self, row: EpisodeRow) -> None:
        self.counts["n"] += 1
        outcome = row.get("outcome")
        if outcome in self.counts:
            self.counts[outcome] += 1

    def _postfix(self, bar: tqdm[Any]) -> None:
        bar.set_postfix_str(" ".join(f"{OUTCOME_SHORT[k]} {self.counts[k]}" for k in OUTCOME_CLASSES), refresh=False)

    def update(self, row: EpisodeRow) -> None:
        self._count(row)
        if self.bar is not None:
            self._postfix(self.bar)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_suite(
    suite: Suite,
    out_dir: Path,
    workers: Optional[int] = None,
    address: Optional[str] = None,
    resume: bool = False,
    keep_runs: bool = False,
    progress: bool = True,
    signals: Optional[SignalGuard] = None,
    lock: bool = True,
    target: Optional[Target] = None,
) -> tuple[list[EpisodeRow], bool]:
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


def _run_locked(suite: Suite, out_dir: Path, target: Target, resume: bool, keep_runs: bool, progress: bool,
                signals: Optional[SignalGuard]) -> tuple[list[EpisodeRow], bool]:
    jsonl = out_dir / EPISODES_FILE
    old = read_rows(jsonl)
    if old and not resume:
        raise ConfigError(f"{jsonl}: already holds {len(old)} episodes; pass --resume to finish the suite, or another --out")
    wanted = {e.key: e for e in suite.episodes}
    done: dict[tuple[str, str, int], EpisodeRow] = {}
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
    ray: Optional[ModuleType] = None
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

    def record(row: EpisodeRow, stopping: bool = False) -> None:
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

            raise RunInterrupted(signals.received[0])

    global _local_signals
    try:
        if target.kind == "process":
            _local_signals = signals
            for task in tasks:
                record(run_episode(task))
        elif tasks:
            assert ray is not None  # connected above for every target but this process
            _run_on_ray(ray, tasks, record, signals)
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


