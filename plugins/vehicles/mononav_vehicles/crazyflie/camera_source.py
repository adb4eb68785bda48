"""The live camera: an OpenCV capture read in its own thread, keeping only the newest frame.

Analog FPV receivers show up as USB video devices that buffer frames; reading continuously and
keeping the last one (the original's "bufferless" VideoCapture) means the pipeline always gets
the most recent image, stamped with the host clock when it was read. A video file plays at its
own frame rate, as a live camera would deliver it, and simply stops at its end (which the
camera-timeout monitor then reports).
"""

from __future__ import annotations

import os
import re
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Union

import numpy as np

from .errors import CrazyflieError


def video_device_problem(index: int, dev: Path = Path("/dev")) -> Optional[str]:
    """Why capture device ``index`` cannot open on this machine, found without opening it (an open
    grabs the device and can take seconds), or None. Only on Linux, where OpenCV's index N is
    ``/dev/videoN`` (V4L2); elsewhere indices name no file and the camera's start decides."""
    if not sys.platform.startswith("linux"):
        return None
    present = sorted((p for p in dev.glob("video*") if re.fullmatch(r"video\d+", p.name)), key=lambda p: int(p.name[5:]))
    found = ", ".join(str(p) for p in present) or "none"
    fix = "connect the video receiver, or set vehicle.camera_source to its index, a video file or a stream URL"
    device = (present[0] if present else None) if index < 0 else dev / f"video{index}"  # -1: the first one
    if device is None or not device.exists():
        wanted = f"video device {device}" if device is not None else "video device"
        return f"camera_source {index}: no {wanted} on this machine (video devices: {found}); {fix}"
    if not os.access(device, os.R_OK | os.W_OK):  # V4L2 opens read-write
        return (f"camera_source {index}: no permission to open {device} "
                "(add your user to the 'video' group and log in again)")
    return None


def refuse_missing_video_device(source: Union[int, str]) -> None:
    """A ValueError naming ``video_device_problem`` when ``source`` is a device index this
    machine lacks: the config's mistake, refused while the vehicle is built, before anything
    starts (files and URLs are left to the camera's start)."""
    if isinstance(source, int) and (problem := video_device_problem(source)) is not None:
        raise ValueError(problem)


@dataclass(frozen=True)
class CapturedFrame:
    """``image``: HxWx3 uint8 RGB; ``time_s``: host (vehicle) clock at capture; ``index``: 0, 1, ..."""

    image: np.ndarray
    time_s: float
    index: int


class CameraThread:
    """A camera read in its own thread that keeps only the newest frame: what the live capture
    (:class:`FrameSource`) and the MAVLink vehicle's rendered camera share. The reader's thread
    stores ``_latest`` under ``_lock`` and stops on ``_stop``; ``ended`` (and ``error``, why)
    say that no frame will come any more, for the camera-timeout monitor."""

    def __init__(self) -> None:
        self._latest: Optional[CapturedFrame] = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.ended = False
        self.error: Optional[str] = None

    def _start_thread(self, run: Callable[[], None], name: str) -> None:
        self._thread = threading.Thread(target=run, name=name, daemon=True)
        self._thread.start()

    def latest(self) -> Optional[CapturedFrame]:
        with self._lock:
            return self._latest

    def _first_frame(self, timeout_s: float) -> Optional[CapturedFrame]:
        """The first frame within ``timeout_s``, or None when none came by then or the reader ended."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            frame = self.latest()
            if frame is not None:
                return frame
            if self.ended:
                break
            time.sleep(0.005)
        return None

    def close(self) -> None:
        """End the thread (it stops within one read or render)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


class FrameSource(CameraThread):
    """``source``: a device index, a video file path or a stream URL."""

    def __init__(self, source: Union[int, str], clock: Callable[[], float],
                 width: Optional[int] = None, height: Optional[int] = None):
        super().__init__()
        self.source = source
        self._clock = clock
        self._width = width
        self._height = height
        self._is_file = isinstance(source, str) and "://" not in source
        self._cap = None

    def start(self) -> None:
        import cv2

        if self._is_file and not os.path.isfile(self.source):
            raise CrazyflieError(f"vehicle.camera_source: no such video file {self.source}")
        cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            raise CrazyflieError(
                f"vehicle.camera_source: cannot open {self.source!r} "
                "(for a USB receiver try device indices 0, 1, 2; check permissions on /dev/video*)"
            )
        if not self._is_file:
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
            if self._width:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, self._width)
            if self._height:
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self._height)
        fps = cap.get(cv2.CAP_PROP_FPS) if self._is_file else 0.0
        self._frame_period_s = 1.0 / fps if fps and 0 < fps < 1000 else (1.0 / 30.0 if self._is_file else 0.0)
        self._cap = cap
        self._start_thread(self._run, "CrazyflieCamera")

    def _run(self) -> None:
        import cv2

        index = 0
        next_time = time.monotonic()
        while not self._stop.is_set():
            ok, bgr = self._cap.read()
            if not ok or bgr is None:
                if self._is_file:
                    self.ended = True
                    return
                self._stop.wait(0.005)  # a live device hiccup: keep trying; the timeout monitor decides
                continue
            stamp = self._clock()
            if bgr.ndim == 2:
                rgb = cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB)
            else:
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            with self._lock:
                self._latest = CapturedFrame(rgb, stamp, index)
            index += 1
            if self._frame_period_s:
                next_time += self._frame_period_s
                self._stop.wait(max(0.0, next_time - time.monotonic()))

    def wait_first(self, timeout_s: float) -> CapturedFrame:
        frame = self._first_frame(timeout_s)
        if frame is None:
            raise CrazyflieError(
                f"vehicle.camera_source {self.source!r} delivered no frame within {timeout_s:g} s "
                "(is the video receiver on and tuned to the camera's channel?)"
            )
        return frame

    def close(self) -> None:
        super().close()
        if self._cap is not None:
            self._cap.release()
            self._cap = None
