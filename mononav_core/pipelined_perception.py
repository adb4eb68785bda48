"""Depth estimation on a worker thread, overlapping with fusion and planning (issue 18, item 4).

The loop submits each frame together with everything that must stay attached to it (its pose,
index, timestamp) as one immutable *job*; the worker runs the slow stage (depth) on it and hands
back a result that carries the very same job. The loop then fuses ``result.output`` with
``result.job``'s pose, so a depth map can never be paired with another frame's pose.

Queues hold one item and the newest wins: a frame submitted while an older one is still waiting
replaces it (the older is dropped and counted), and an unread result is replaced by a newer
one. The replanning rate is therefore set by the slowest stage, not by the sum of the stages,
and latency never grows with a backlog. A worker exception is re-raised in the caller's thread
at the next ``poll``/``wait``/``submit``, so the loop's fault path (hover, land, save) runs
there. torch and the ONNX/OpenVINO runtimes release the GIL while computing, so a thread is
enough; the GIL-bound Python parts of the other stages overlap with the native inference.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Generic, Optional, TypeVar

J = TypeVar("J")
R = TypeVar("R")


@dataclass(frozen=True)
class PerceptionResult(Generic[J, R]):
    job: J  # the submitted job itself (frame, pose, ...): what ``output`` was computed from
    output: R
    started_s: float  # time.monotonic() when the worker took the job
    finished_s: float


@dataclass(frozen=True)
class PipelineStats:
    submitted: int
    processed: int
    dropped_inputs: int  # replaced before the worker took them
    dropped_results: int  # replaced before the caller read them


class _Slot(Generic[J]):
    """A one-item mailbox where a put replaces what is there."""

    def __init__(self, cond: threading.Condition):
        self._cond = cond
        self._item: Optional[J] = None
        self._full = False

    def put(self, item: J) -> bool:
        """Store ``item``; True when it replaced an unread one. Caller holds the condition."""
        replaced = self._full
        self._item, self._full = item, True
        self._cond.notify_all()
        return replaced

    def take(self) -> Optional[J]:
        item, self._item, self._full = self._item, None, False
        return item

    @property
    def full(self) -> bool:
        return self._full


class PipelinedPerception(Generic[J, R]):
    """Runs ``process(job) -> output`` on one worker thread, newest job first, one at a time."""

    def __init__(self, process: Callable[[J], R], name: str = "perception"):
        self._process = process
        self._cond = threading.Condition()
        self._inbox: _Slot[J] = _Slot(self._cond)
        self._outbox: _Slot[PerceptionResult[J, R]] = _Slot(self._cond)
        self._error: Optional[BaseException] = None
        self._closed = False
        self._busy = False
        self._submitted = self._processed = self._dropped_in = self._dropped_out = 0
        self._thread = threading.Thread(target=self._run, name=f"mononav-{name}", daemon=True)
        self._thread.start()

    # -- caller side ------------------------------------------------------------------------------
    def submit(self, job: J) -> bool:
        """Queue ``job`` for the worker, never blocking; True when it replaced a waiting job."""
        with self._cond:
            self._raise_if_failed()
            if self._closed:
                raise RuntimeError("pipelined perception is closed")
            self._submitted += 1
            replaced = self._inbox.put(job)
            self._dropped_in += int(replaced)
            return replaced

    def poll(self) -> Optional[PerceptionResult[J, R]]:
        """The newest finished result not read yet, or None; never blocks."""
        with self._cond:
            self._raise_if_failed()
            return self._outbox.take() if self._outbox.full else None

    def wait(self, timeout_s: Optional[float] = None) -> Optional[PerceptionResult[J, R]]:
        """Block until a result is ready (None on timeout or once closed with nothing pending)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while not self._outbox.full and self._error is None and not (self._closed and not self._busy and not self._inbox.full):
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            self._raise_if_failed()
            return self._outbox.take() if self._outbox.full else None

    def wait_idle(self, timeout_s: Optional[float] = None) -> bool:
        """Block until no job is waiting or running; False on timeout. Re-raises a worker fault."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while (self._busy or self._inbox.full) and self._error is None:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._cond.wait(remaining)
            self._raise_if_failed()
            return True

    @property
    def idle(self) -> bool:
        """No job waiting or running (a result may still be unread)."""
        with self._cond:
            return not self._busy and not self._inbox.full

    @property
    def stats(self) -> PipelineStats:
        with self._cond:
            return PipelineStats(self._submitted, self._processed, self._dropped_in, self._dropped_out)

    def close(self, timeout_s: float = 10.0) -> bool:
        """Stop taking jobs, drop a waiting one, let a running one finish; True if the worker ended."""
        with self._cond:
            self._closed = True
            if self._inbox.full:
                self._inbox.take()
                self._dropped_in += 1
            self._cond.notify_all()
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- worker side ------------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._inbox.full and not self._closed:
                    self._cond.wait()
                if self._closed and not self._inbox.full:
                    return
                job = self._inbox.take()
                self._busy = True
            started = time.monotonic()
            try:
                output = self._process(job)
            except BaseException as exc:  # handed to the caller's thread, which owns the fault path
                with self._cond:
                    self._error, self._busy, self._closed = exc, False, True
                    self._cond.notify_all()
                return
            result = PerceptionResult(job, output, started, time.monotonic())
            with self._cond:
                self._processed += 1
                self._dropped_out += int(self._outbox.put(result))
                self._busy = False
                self._cond.notify_all()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise self._error
