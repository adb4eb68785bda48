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

:class:`DepthWorker` is the navigation loop's use of it (``run.pipelined_depth``): the worker
retargets and estimates depth (:meth:`FramePipeline.estimate`), the loop's thread fuses
(:meth:`FramePipeline.fuse`), so the map and the planner are only ever touched by the loop.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Generic, Optional, TYPE_CHECKING, TypeVar

import numpy as np

from .types import Observation

if TYPE_CHECKING:
    from .pipeline import DepthEstimate, FramePipeline, FrameRecord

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
    failed: int = 0  # 1 once a job raised (the worker then stops)


class _Slot(Generic[J]):
    """A one-item mailbox where a put replaces what is there."""

    def __init__(self, cond: threading.Condition) -> None:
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

    def __init__(self, process: Callable[[J], R], name: str = "perception") -> None:
        self._process = process
        self._cond = threading.Condition()
        self._inbox: _Slot[J] = _Slot(self._cond)
        self._outbox: _Slot[PerceptionResult[J, R]] = _Slot(self._cond)
        self._error: Optional[BaseException] = None
        self._closed = False
        self._busy = False
        self._running: Optional[J] = None  # the job the worker is processing (what it is left in, if it hangs)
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
            return PipelineStats(self._submitted, self._processed, self._dropped_in, self._dropped_out,
                                 int(self._error is not None))

    @property
    def alive(self) -> bool:
        """The worker thread is still running (a job may be finishing after ``close``)."""
        return self._thread.is_alive()

    @property
    def in_progress(self) -> Optional[J]:
        """The job the worker is processing now, or None."""
        with self._cond:
            return self._running

    def close(self, timeout_s: float = 10.0) -> bool:
        """Stop taking jobs, drop a waiting one, let a running one finish; True if the worker ended.
        ``timeout_s=0`` only asks it to stop; calling again waits for it."""
        with self._cond:
            self._closed = True
            if self._inbox.full:
                self._inbox.take()
                self._dropped_in += 1
            self._cond.notify_all()
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def __enter__(self) -> PipelinedPerception[J, R]:
        return self

    def __exit__(self, *exc: object) -> None:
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
                assert job is not None  # the inbox is full here
                self._busy, self._running = True, job
            started = time.monotonic()
            try:
                output = self._process(job)
            except BaseException as exc:  # handed to the caller's thread, which owns the fault path
                with self._cond:
                    self._error, self._busy, self._closed, self._running = exc, False, True, None
                    self._cond.notify_all()
                return
            result = PerceptionResult(job, output, started, time.monotonic())
            with self._cond:
                self._processed += 1
                self._dropped_out += int(self._outbox.put(result))
                self._busy, self._running = False, None
                self._cond.notify_all()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise self._error


# -- the navigation loop's depth worker -----------------------------------------------------------
WARM_START_WAIT_S = 10.0  # the longest the loop waits for its first depth when no frame timeout is set


@dataclass(frozen=True)
class DepthJob:
    """One frame to estimate. ``observation.frame`` carries the pose (``T_world_camera``), index
    and capture time, copied and read-only so nothing can change them while the worker runs;
    ``observed_s``: the vehicle clock when the loop observed it (the depth's age is measured
    from it by the blind-flight watch)."""

    observation: Observation
    observed_s: float

    @classmethod
    def of(cls, observation: Observation, observed_s: float) -> "DepthJob":
        frame = observation.frame
        assert frame is not None  # the loop submits only observations with a frame
        pose = np.array(frame.T_world_camera, dtype=np.float64)
        image = np.array(frame.image)
        pose.flags.writeable = image.flags.writeable = False
        return cls(replace(observation, frame=replace(frame, T_world_camera=pose, image=image)), float(observed_s))


@dataclass(frozen=True)
class Fusion:
    """A fused frame: its record, its job, and the newest frame the loop had observed then."""

    record: "FrameRecord"
    job: DepthJob
    newest_frame_index: Optional[int]
    latency_s: float  # vehicle clock from observing the frame to fusing it


class DepthWorker:
    """Depth on a worker thread for the loop: ``step`` submits the newest frame and fuses the
    newest finished estimate, if any, with that estimate's own frame pose.

    The loop blocks only before its first fusion (at most ``warm_wait_s``): until the map has
    seen one frame, planning would check paths against nothing. Afterwards it never waits; a
    worker that stops delivering leaves the blind-flight watch without fresh depth, which stops
    the run. A worker failure is raised by ``step`` in the loop's thread.
    """

    def __init__(self, pipeline: "FramePipeline", warm_wait_s: Optional[float]) -> None:
        self._pipeline = pipeline
        self._warm_wait_s = WARM_START_WAIT_S if warm_wait_s is None else float(warm_wait_s)
        self._perception: Optional[PipelinedPerception[DepthJob, DepthEstimate]] = None
        self.fusions = 0
        self.warm_wait_s = 0.0  # wall time spent waiting for the first depth
        self.ended: Optional[bool] = None  # after close: whether the thread ended
        self.left_in_frame: Optional[int] = None  # after a close that gave up: the frame the worker was estimating

    def step(self, observation: Observation, now_s: float, clock: Callable[[], float]) -> Optional[Fusion]:
        frame = observation.frame
        if frame is not None:
            if self._perception is None:  # started at the first frame: a run refused earlier starts no thread
                self._perception = PipelinedPerception(self._estimate, name="depth")
            self._perception.submit(DepthJob.of(observation, now_s))
        perception = self._perception
        if perception is None:
            return None
        result = perception.poll()
        if result is None and self.fusions == 0 and not perception.idle:
            t0 = time.monotonic()
            result = perception.wait(self._warm_wait_s)
            self.warm_wait_s += time.monotonic() - t0
        if result is None:
            return None
        estimate = result.output
        if estimate.observation is not result.job.observation:  # the invariant this class exists for
            raise RuntimeError("pipelined depth: an estimate came back with another frame's observation")
        record = self._pipeline.fuse(estimate)
        self.fusions += 1
        newest = frame.index if frame is not None else None
        return Fusion(record, result.job, newest, clock() - result.job.observed_s)

    def _estimate(self, job: DepthJob) -> DepthEstimate:
        estimate = self._pipeline.estimate(job.observation)
        assert estimate is not None  # None only for an observation without a frame, which DepthJob.of refuses
        return estimate

    @property
    def alive(self) -> bool:
        return self._perception is not None and self._perception.alive

    def close(self, timeout_s: float = 10.0) -> bool:
        """Stop the worker (``timeout_s=0``: only ask); True once its thread has ended."""
        if self._perception is None:
            self.ended = True
            return True
        self.ended = self._perception.close(timeout_s)
        # Read when the wait gave up, from the worker's own bookkeeping: what the summary says
        # then holds whatever the abandoned thread does later.
        job = None if self.ended else self._perception.in_progress
        self.left_in_frame = job.observation.frame.index if job is not None and job.observation.frame is not None else None
        return self.ended

    def report(self) -> dict[str, Any]:
        """For the run summary: frames submitted, estimated, fused, dropped, and the warm-start wait."""
        if self._perception is None:
            return {"submitted": 0, "estimated": 0, "fused": 0, "dropped_frames": 0, "warm_start_wait_s": 0.0,
                    "worker_ended": True, "worker_left_in_frame": None}
        s = self._perception.stats
        return {"submitted": s.submitted, "estimated": s.processed, "fused": self.fusions,
                "dropped_frames": s.dropped_inputs, "dropped_estimates": s.dropped_results, "failed": s.failed,
                "warm_start_wait_s": round(self.warm_wait_s, 3), "worker_ended": bool(self.ended),
                "worker_left_in_frame": self.left_in_frame}
