"""What the live vehicles (Crazyflie, MAVLink) share: flying on the host's wall clock.

Both run a setpoint thread and a camera thread beside the navigation loop's thread, so the
same steps recur: start or close what started, wait while the safety checks run, check the
camera's first frame against the calibration, pose each new frame at its capture time, and
close by landing first and then every part, reporting each part that failed to close.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable, Iterable, Optional, Protocol

import numpy as np

from mononav_core.camera import CameraModel
from mononav_core.types import Frame, VehicleState

if TYPE_CHECKING:  # the vehicles' packages import this module: no import of theirs at run time
    from .crazyflie.camera_source import CapturedFrame

__all__ = ["POLL_S", "Lifecycle", "NewFrames", "close_parts", "frame_size_problem", "land_then_close", "poll", "sleep_until",
           "start_or_close"]

POLL_S = 0.005  # how often a wait looks at the safety checks (the setpoint thread flies meanwhile)


class _Closable(Protocol):
    def close(self) -> None: ...


class _Stream(Protocol):
    def stop(self) -> None: ...


class Lifecycle:
    """Where a live vehicle is between ``start()`` and ``close()``: ``started`` (start() was
    called), ``flying`` (took off, until landing begins), ``landed`` (landing begun, or the
    motors cut: never twice), ``closed``. Each step's guard is here, once."""

    def __init__(self, vehicle: str) -> None:
        self._vehicle = vehicle
        self.started = False
        self.flying = False
        self.landed = False
        self.closed = False

    def begin_start(self) -> None:
        if self.started:
            raise RuntimeError(f"{self._vehicle}.start() called twice")
        self.started = True

    def begin_landing(self) -> bool:
        """False when there is nothing to land (never started, or landing began already); else
        the vehicle lands from here on, flying no more."""
        if not self.started or self.landed:
            return False
        self.landed, self.flying = True, False
        return True

    def motors_cut(self) -> None:
        self.landed, self.flying = True, False

    @property
    def may_fly(self) -> bool:
        """Started and not landing: what ``close()`` must land first."""
        return self.started and not self.landed

    def begin_close(self) -> bool:
        """False when closed already (close is safe to call twice)."""
        if self.closed:
            return False
        self.closed = True
        return True


def start_or_close(start: Callable[[], VehicleState], close: Callable[[], None]) -> VehicleState:
    """``start()``; when it fails (Ctrl-C included), ``close()`` first (it lands whatever took
    off and ends the threads), then the failure goes on."""
    try:
        return start()
    except BaseException:
        close()
        raise


def sleep_until(clock: Callable[[], float], end_s: float, stop_reason: Callable[[float], Optional[str]]) -> Optional[str]:
    """Sleep on ``clock`` until ``end_s``, asking ``stop_reason(now)`` every ``POLL_S`` (and
    once more at the end): its first reason ends the wait and is returned; None at ``end_s``."""
    while True:
        now = clock()
        reason = stop_reason(now)
        if reason is not None:
            return reason
        if now >= end_s:
            return None
        time.sleep(min(POLL_S, end_s - now))


def poll(predicate: Callable[[], bool], timeout_s: float, period_s: float = POLL_S) -> bool:
    """True as soon as ``predicate()`` holds, asked every ``period_s`` for ``timeout_s`` (wall
    clock); at the timeout, its last answer."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


def frame_size_problem(image: np.ndarray, camera: CameraModel) -> Optional[str]:
    """Why frames of ``image``'s size cannot be used with the calibration ``camera``, or None."""
    h, w = image.shape[:2]
    if (w, h) == (camera.width, camera.height):
        return None
    return (f"vehicle.camera_source delivers {w}x{h} frames but the calibration is {camera.width}x{camera.height}; "
            "calibrate at this size or set vehicle.capture_width / capture_height")


class NewFrames:
    """Hands each captured frame to the loop once, numbered 0, 1, ... as delivered, posed like any
    camera: the state estimate interpolated at its capture time."""

    def __init__(self) -> None:
        self.delivered = 0
        self._last_index = -1

    def frame(self, captured: Optional[CapturedFrame], pose_at: Callable[[float], Optional[np.ndarray]],
              state: VehicleState, camera: CameraModel, T_body_camera: np.ndarray) -> Optional[Frame]:
        """The frame for ``captured``, or None when there is none or it was handed on already.
        ``pose_at(t)``: T_world_body interpolated in the state history (asked only for a new
        frame); ``state``'s pose when it cannot say where the body was at capture."""
        if captured is None or captured.index == self._last_index:
            return None
        self._last_index = captured.index
        T_world_body = pose_at(captured.time_s)
        if T_world_body is None:
            T_world_body = state.T_world_body
        frame = Frame(captured.image, camera, captured.time_s, T_world_body @ T_body_camera, index=self.delivered)
        self.delivered += 1
        return frame


def close_parts(parts: Iterable[tuple[str, Optional[_Closable]]]) -> list[str]:
    """Close every part that exists, in order, even after one fails; each failure as
    'what: ExceptionType: message'."""
    problems: list[str] = []
    for what, part in parts:
        if part is not None:
            try:
                part.close()
            except Exception as exc:  # close the other parts first; the caller reports every failure
                problems.append(f"{what}: {type(exc).__name__}: {exc}")
    return problems


def land_then_close(land: Optional[Callable[[], None]], stream: Optional[_Stream],
                    parts: Iterable[tuple[str, Optional[_Closable]]]) -> list[str]:
    """A live vehicle's close: ``land()`` when it may still fly (None: it may not), then, even
    when landing raised, stop the setpoint ``stream`` and close the ``parts`` (``close_parts``).
    Returns their failures; when landing raised, its error goes on and theirs are dropped."""
    problems: list[str] = []
    try:
        if land is not None:
            land()
    finally:
        if stream is not None:
            stream.stop()
        problems = close_parts(parts)
    return problems
