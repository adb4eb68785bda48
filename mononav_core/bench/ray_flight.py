"""Episodes flown on Ray (local or a cluster): a bounded window of tasks, one row each, and
on a signal the episodes in flight landed (issue 24 N20): the driver raises a stop flag (a
:class:`StopFlag` actor) that each episode polls (:class:`StopWatcher`), and each ends at its
next safe point; only the episodes that have not finished within the grace period are then
killed (``ray.cancel(force=True)``). ``ray.cancel`` without force is not used: under load the
driver's core worker once aborted (task_manager.cc, CompletePendingTask) when an episode
cancelled that way returned its landed result.

The driver takes SIGINT / SIGTERM / SIGHUP back from ``ray.init`` (which installs its own
SIGTERM handler, and whose native failure handler would print a stack dump) once connected.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from types import ModuleType, TracebackType
from typing import TYPE_CHECKING, Any, Callable, Optional, Protocol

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


# How long a stopped episode on Ray may take to reach its next safe point (the end of a step's
# or a frame's hooks) before the stop interrupts it wherever it is (a plugin blocked in one call).
RAY_CANCEL_SAFE_POINT_S = 5.0

# How often an episode on Ray asks the driver's stop flag, and how long one answer may take (a
# flag that does not answer, e.g. its actor still starting, is asked again; a vanished one ends
# the watching).
RAY_STOP_POLL_S = 0.5
RAY_STOP_ANSWER_S = 1.0


# The signals a guard handles (a forced stop is delivered as one of them, else as SIGINT).
_HANDLED_HERE = frozenset(int(s) for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", signal.SIGINT)))


class CancelGuard(SignalGuard):
    """The signal guard of an episode in a Ray worker (24 N20). A stop (the driver's stop flag,
    through :meth:`request_stop` from the :class:`StopWatcher` thread) or a signal that reaches
    the worker (SIGINT from a terminal, SIGTERM) must not end the episode at whatever Python
    instruction runs: raised there it could cut a frame between its counters, frames.csv and
    its recording files, which then disagree. So the first stop or signal is only noted, and
    the episode ends at its next safe point (:class:`SafePoints`: after a step's or a frame's
    hooks, every file written) the way any signal ends it: hover, land, save. If no safe
    point comes within ``safe_point_s`` (a plugin blocked in one call), or a second signal
    comes, it is raised where the episode is, as a plain guard does. While the ending runs,
    signals are deferred as by any guard."""

    def __init__(self, grace_s: float = 10.0, safe_point_s: float = RAY_CANCEL_SAFE_POINT_S) -> None:
        super().__init__(grace_s)
        self.safe_point_s = float(safe_point_s)
        self.pending: Optional[str] = None
        self._force = False
        self._safe_timer: Optional[threading.Timer] = None
        self._open = False  # between __enter__ and __exit__: a stop asked later is ignored

    def _handler(self, signum: int, frame: object) -> None:
        if self._shield_depth > 0 or self._force or self._kick or self.pending is not None:
            return super()._handler(signum, frame)
        self.request_stop(signal.Signals(signum).name)

    def request_stop(self, signal_name: str) -> None:
        """End the episode at its next safe point, naming ``signal_name`` (as a first signal
        does); callable from any thread. A no-op once a stop or a signal is noted, while the
        ending runs (it is ending already) and outside the guard."""
        if not self._open or self._shield_depth > 0 or self._force or self._kick or self.pending is not None:
            return
        # No lock: this also runs in the main thread's signal handler, which a lock held by the
        # interrupted main thread would deadlock. A race with a signal at most starts a second
        # timer, which finds the stop taken (``pending`` None) or forces it as the first would.
        self.pending = signal_name
        main = threading.main_thread().ident
        assert main is not None  # the main thread runs (it flies the episode)
        number = getattr(signal, signal_name, None)
        signum = int(number) if number in _HANDLED_HERE else int(signal.SIGINT)

        def force() -> None:
            if self.pending is None or not self.active:
                return  # a safe point came first, or the episode ended
            self._force = True
            try:
                signal.pthread_kill(main, signum)  # our handler raises it there
            except (OSError, ValueError):
                pass

        self._safe_timer = threading.Timer(self.safe_point_s, force)
        self._safe_timer.daemon = True
        self._safe_timer.start()

    def __enter__(self) -> CancelGuard:
        super().__enter__()
        self._open = True
        return self

    def at_safe_point(self) -> None:
        if self.pending is None or self._shield_depth > 0:
            return
        name, self.pending = self.pending, None
        if self._safe_timer is not None:
            self._safe_timer.cancel()
        self.received.append(name)
        raise RunInterrupted(name)

    def __exit__(self, *exc: object) -> None:
        self._open = False
        if self._safe_timer is not None:
            self._safe_timer.cancel()
        self.pending = None
        super().__exit__(*exc)


class StopFlag:
    """The driver's stop flag, a Ray actor (``num_cpus=0``) whose handle each episode gets: set
    on a signal with its name; the episodes poll it (:class:`StopWatcher`)."""

    def __init__(self) -> None:
        self.signal_name: Optional[str] = None

    def set(self, signal_name: str) -> None:
        if self.signal_name is None:
            self.signal_name = signal_name

    def get(self) -> Optional[str]:
        return self.signal_name


def ray_flag_poll(flag: Any) -> Callable[[], Optional[str]]:
    """Asks the :class:`StopFlag` actor ``flag`` (a handle): its signal name, or None when it is
    not set or did not answer within ``RAY_STOP_ANSWER_S`` (the unanswered call is awaited
    again, not repeated). Raises when the flag is gone (the driver ended)."""
    import ray
    from ray.exceptions import GetTimeoutError

    waiting: Optional[Any] = None

    def poll() -> Optional[str]:
        nonlocal waiting
        ref = waiting if waiting is not None else flag.get.remote()
        waiting = None
        try:
            answer = ray.get(ref, timeout=RAY_STOP_ANSWER_S)
        except GetTimeoutError:
            waiting = ref
            return None
        return str(answer) if answer is not None else None

    return poll


class StopWatcher:
    """While an episode on Ray flies: a daemon thread that asks ``poll`` (the driver's stop flag;
    any callable returning a signal name or None) every ``interval_s`` and, once it names a
    signal, ends the episode through ``guard.request_stop`` (its next safe point). Any error
    from ``poll`` (the flag gone with its driver) ends the watching quietly: Ray then ends the
    worker. Leaving the ``with`` stops the thread (a worker flies several episodes)."""

    def __init__(self, guard: CancelGuard, poll: Callable[[], Optional[str]], interval_s: float = RAY_STOP_POLL_S) -> None:
        self.guard = guard
        self.poll = poll
        self.interval_s = float(interval_s)
        self._done = threading.Event()
        self.thread = threading.Thread(target=self._watch, name="mononav-stop-flag", daemon=True)

    def _watch(self) -> None:
        while not self._done.is_set():  # asked at once too: an episode started after the stop ends soon
            try:
                name = self.poll()
            except Exception:
                return
            if name and not self._done.is_set():
                self.guard.request_stop(name)
                return
            self._done.wait(self.interval_s)

    def __enter__(self) -> StopWatcher:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        # An answer in progress takes at most RAY_STOP_ANSWER_S; should it take longer, the thread
        # ends when it comes, and the guard it holds ignores a stop once the episode is over.
        self.thread.join(timeout=RAY_STOP_ANSWER_S + 1.0)


class SafePoints:
    """Hook plugin of an episode on Ray: where a noted stop ends the flight (``trylast``: after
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


def _run_on_ray(ray: ModuleType, tasks: list[EpisodeTask], record: RowRecorder,
                signals: Optional[SignalGuard] = None) -> None:
    # SPREAD: episodes go to every node of a cluster; no retries: a crash is an error row.
    # max_calls: a worker process is replaced after that many episodes. Measured 2026-12-20:
    # inside Ray workers, rrtstar episodes grew the worker by ~0.35 GB each (7 GB after ~20 on
    # a 24 GB machine, then Ray's OOM killer ended one as an error row); the same episodes in
    # one plain process did not grow. The cause is not found; recycling bounds the memory
    # for one worker start per RAY_EPISODES_PER_WORKER episodes.
    from .execute import _ray_episode

    remote = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD",
                        max_calls=RAY_EPISODES_PER_WORKER)(_ray_episode)
    # The stop flag takes no CPU: it must run even when every CPU flies an episode.
    flag = ray.remote(num_cpus=0, max_restarts=0)(StopFlag).remote()
    capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
    queue = list(tasks)
    pending: Pending = {}
    try:
        while queue or pending:
            # A bounded window (2 per CPU) keeps a 10,000-episode sweep's bookkeeping small.
            while queue and len(pending) < 2 * capacity:
                task = queue.pop(0)
                pending[remote.remote(task, flag)] = task
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                task = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # the worker died (killed, out of memory): an error row
                    row = _failed_row(task, exc)
                record(row)
    except KeyboardInterrupt as exc:
        _land_in_flight(ray, pending, record, flag, _signal_name(exc, signals))
        raise


def _signal_name(exc: KeyboardInterrupt, signals: Optional[SignalGuard]) -> str:
    """The signal the driver got, for the episodes' summaries. Not always on the exception:
    raised inside ``ray.wait`` the guard's RunInterrupted comes out as Ray's own bare
    KeyboardInterrupt; the guard noted the signal first. Else SIGINT, as a Ctrl-C."""
    name = getattr(exc, "signal_name", None)
    if not name and signals is not None:
        name = signals.first_signal
    return str(name) if name else "SIGINT"


def _land_in_flight(ray: ModuleType, pending: Pending, record: RowRecorder, flag: Any, signal_name: str) -> None:
    """Interrupted: each running episode is ended the safe way (hover, land, save) by its loop:
    the stop flag ``flag`` (a :class:`StopFlag` handle) is set to ``signal_name``, which each
    episode's :class:`StopWatcher` sees within ``RAY_STOP_POLL_S`` and its guard acts on at the
    next safe point. Episodes that finish within ``RAY_LANDING_GRACE_S`` and are real results
    are still recorded; only those not finished by then are killed (``ray.cancel`` with force:
    a finished task is never cancelled). A second signal kills them at once. Limit: a plugin
    blocked inside one call gets a signal in its main thread after ``RAY_CANCEL_SAFE_POINT_S``
    (a sleep or socket read then ends); a call that does not give Python control back is
    killed after the grace period."""
    if not pending:
        return
    refs = list(pending)
    print(f"mononav: landing the {len(refs)} episode(s) in flight (at most {RAY_LANDING_GRACE_S:g} s; signal again "
          "to stop them at once)", file=sys.stderr)
    with _suppress_any():
        flag.set.remote(signal_name)  # not awaited: the episodes read it at their next poll
    finished: set[Any] = set()
    try:
        deadline = time.monotonic() + RAY_LANDING_GRACE_S
        left = refs
        while left and time.monotonic() < deadline:
            ready, left = ray.wait(left, num_returns=len(left), timeout=min(1.0, max(0.0, deadline - time.monotonic())))
            for ref in ready:
                finished.add(ref)
                try:
                    row = ray.get(ref)
                except Exception:
                    continue  # the worker died, or was ended by the stop before it had a row: no result
                with _suppress_any():
                    record(row, stopping=True)
    except KeyboardInterrupt:
        pass
    finally:
        for ref in refs:
            if ref not in finished:
                with _suppress_any():
                    ray.cancel(ref, force=True)
