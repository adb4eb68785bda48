"""Episodes flown on Ray (local or a cluster): a bounded window of tasks, one row each, and
on a signal the episodes in flight landed through ``ray.cancel`` (issue 24 N20).

The driver takes SIGINT / SIGTERM / SIGHUP back from ``ray.init`` (which installs its own
SIGTERM handler, and whose native failure handler would print a stack dump) once connected.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from types import ModuleType, TracebackType
from typing import TYPE_CHECKING, Any, Optional, Protocol

from ..hooks import hookimpl
from ..signals import RunInterrupted, SignalGuard
from ..errors import first_line as one_line
from .cluster import Target

if TYPE_CHECKING:  # annotations only (execute imports this module)
    from ..loop import Run, StepRecord
    from ..pipeline import FrameRecord
    from .execute import EpisodeRow, EpisodeTask

# On an interruption, how long episodes in flight on Ray get to land and save before their
# workers are killed (a second signal kills them at once).
RAY_LANDING_GRACE_S = 60.0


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

    def __init__(self, grace_s: float = 10.0, safe_point_s: float = RAY_CANCEL_SAFE_POINT_S) -> None:
        super().__init__(grace_s)
        self.safe_point_s = float(safe_point_s)
        self.pending: Optional[str] = None
        self._force = False
        self._safe_timer: Optional[threading.Timer] = None

    def _handler(self, signum: int, frame: object) -> None:
        if self._shield_depth > 0 or self._force or self._kick or self.pending is not None:
            return super()._handler(signum, frame)
        self.pending = signal.Signals(signum).name
        main = threading.main_thread().ident
        assert main is not None  # the main thread runs: this handler runs in it

        def force() -> None:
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

    def __exit__(self, *exc: object) -> None:
        if self._safe_timer is not None:
            self._safe_timer.cancel()
        self.pending = None
        super().__exit__(*exc)


class SafePoints:
    """Hook plugin of an episode on Ray: where a noted cancel ends the flight (``trylast``: after
    the recorder has written the step's row, or the frame's row and recording files)."""

    def __init__(self, guard: CancelGuard) -> None:
        self.guard = guard

    @hookimpl(trylast=True)
    def mononav_step(self, run: Run, record: StepRecord) -> None:
        self.guard.at_safe_point()

    @hookimpl(trylast=True)
    def mononav_frame_processed(self, run: Run, record: FrameRecord) -> None:
        self.guard.at_safe_point()


class _suppress_any:
    def __enter__(self) -> _suppress_any:
        return self

    def __exit__(self, kind: Optional[type[BaseException]], exc: Optional[BaseException],
                 tb: Optional[TracebackType]) -> bool:
        return kind is not None and issubclass(kind, Exception)


def _connect(target: Target, signals: Optional[SignalGuard]) -> ModuleType:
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


class RowRecorder(Protocol):
    """What takes each finished row (``stopping``: while the episodes in flight land)."""

    def __call__(self, row: EpisodeRow, stopping: bool = False) -> None: ...


# Ray's ObjectRef of each running episode -> its task (keys untyped: ObjectRef's typing differs
# across the Ray versions the bench extra allows; the value quoted: imported for annotations only).
Pending = dict[Any, "EpisodeTask"]


def _failed_row(task: EpisodeTask, exc: BaseException) -> EpisodeRow:
    return {"case": task["case"], "family": task["family"], "expect": task["expect"], "variant": task["variant"],
            "seed": task["seed"], "overrides": task["overrides"], "outcome": "error", "summary": None,
            "failure": f"worker failed: {one_line(exc)}", "wall_s": None, "node": None, "pid": None,
            "run_dir": task.get("run_dir")}


def _run_on_ray(ray: ModuleType, tasks: list[EpisodeTask], record: RowRecorder) -> None:
    # SPREAD: episodes go to every node of a cluster; no retries: a crash is an error row.
    # max_calls: a worker process is replaced after that many episodes. Measured 2026-12-20:
    # inside Ray workers, rrtstar episodes grew the worker by ~0.35 GB each (7 GB after ~20 on
    # a 24 GB machine, then Ray's OOM killer ended one as an error row); the same episodes in
    # one plain process did not grow. The cause is not found; recycling bounds the memory
    # for one worker start per RAY_EPISODES_PER_WORKER episodes.
    from .execute import _ray_episode

    remote = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD",
                        max_calls=RAY_EPISODES_PER_WORKER)(_ray_episode)
    capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = list(tasks)
    pending: Pending = {}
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


def _land_in_flight(ray: ModuleType, pending: Pending, record: RowRecorder) -> None:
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
