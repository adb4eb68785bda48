"""PipelinedPerception: newest-wins one-frame queues, the pose travelling with its frame, faults."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from mononav_core.pipelined_perception import PipelinedPerception


@dataclass(frozen=True)
class Job:
    index: int
    image: np.ndarray
    T_world_camera: np.ndarray


def make_job(i: int) -> Job:
    pose = np.eye(4)
    pose[0, 3] = float(i)
    return Job(i, np.full((4, 4), i, dtype=np.float32), pose)


class Gate:
    """A process() the test releases job by job, so ordering is forced without timing."""

    def __init__(self):
        self.started = threading.Semaphore(0)
        self.release = threading.Semaphore(0)
        self.seen = []

    def __call__(self, job: Job):
        self.seen.append(job.index)
        self.started.release()
        assert self.release.acquire(timeout=10)
        return job.image * 2.0  # "depth" computed from this job's image only


def test_submit_never_blocks_and_the_newest_waiting_frame_wins():
    gate = Gate()
    with PipelinedPerception(gate) as pipe:
        assert pipe.submit(make_job(0)) is False
        assert gate.started.acquire(timeout=10)  # worker busy on job 0
        # the loop keeps going while depth runs: these return at once, each replacing the last
        assert pipe.submit(make_job(1)) is False
        assert pipe.submit(make_job(2)) is True
        assert pipe.submit(make_job(3)) is True
        gate.release.release()
        first = pipe.wait(10)
        assert first.job.index == 0
        assert gate.started.acquire(timeout=10)
        gate.release.release()
        second = pipe.wait(10)
        assert second.job.index == 3, "frames 1 and 2 were superseded before the worker was free"
        assert gate.seen == [0, 3]
        stats = pipe.stats
        assert (stats.submitted, stats.processed, stats.dropped_inputs) == (4, 2, 2)


def test_the_pose_travels_with_its_frame():
    def depth(job: Job):
        time.sleep(0.002)  # slower than the submitting loop below: frames get superseded
        return job.image * 2.0

    results = []
    with PipelinedPerception(depth) as pipe:
        for i in range(40):
            pipe.submit(make_job(i))
            time.sleep(0.0005)
            if (r := pipe.poll()) is not None:
                results.append(r)
        assert pipe.wait_idle(10)
        if (r := pipe.poll()) is not None:
            results.append(r)
        stats = pipe.stats
    assert results and results[-1].job.index == 39, "the last frame submitted is the last one processed"
    for r in results:
        # the depth was computed from exactly this job's image, and this job carries its own pose
        assert np.all(r.output == 2.0 * r.job.index)
        assert r.job.T_world_camera[0, 3] == r.job.index
        assert r.finished_s >= r.started_s
    indices = [r.job.index for r in results]
    assert indices == sorted(set(indices)), "results never go back in time nor repeat"
    assert stats.processed + stats.dropped_inputs == stats.submitted == 40


def test_an_unread_result_is_replaced_by_a_newer_one():
    with PipelinedPerception(lambda job: job.index) as pipe:
        pipe.submit(make_job(0))
        assert pipe.wait_idle(10)
        pipe.submit(make_job(1))
        assert pipe.wait_idle(10)
        assert pipe.poll().output == 1
        assert pipe.poll() is None
        assert pipe.stats.dropped_results == 1


def test_a_worker_fault_reaches_the_caller_thread():
    def boom(job):
        raise FloatingPointError(f"depth failed on frame {job.index}")

    pipe = PipelinedPerception(boom)
    pipe.submit(make_job(7))
    with pytest.raises(FloatingPointError, match="frame 7"):
        pipe.wait(10)
    with pytest.raises(FloatingPointError):
        pipe.submit(make_job(8))
    assert pipe.close(10)


def test_close_ends_the_worker_and_refuses_new_frames():
    gate = Gate()
    pipe = PipelinedPerception(gate)
    pipe.submit(make_job(0))
    assert gate.started.acquire(timeout=10)
    pipe.submit(make_job(1))  # waiting: dropped by close
    gate.release.release()
    assert pipe.close(10)
    assert gate.seen == [0]
    with pytest.raises(RuntimeError, match="closed"):
        pipe.submit(make_job(2))
    assert pipe.wait(0.5).job.index == 0  # the finished result is still readable
    assert pipe.wait(0.5) is None
