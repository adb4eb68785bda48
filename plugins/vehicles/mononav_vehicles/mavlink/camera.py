"""Where the MAVLink vehicle's images come from.

- :class:`CaptureSource`: any OpenCV VideoCapture source, read by the Crazyflie's
  :class:`~mononav_vehicles.crazyflie.camera_source.FrameSource` (newest frame only, stamped on
  arrival); here the stamp is moved back by the measured ``camera_latency_s`` so a frame is posed
  where the vehicle was when it was exposed, and a GStreamer pipeline (``... ! appsink``) counts
  as a live source, not a file.
- :class:`SimRenderSource`: the simulator's renderer (sim/render.py) drawing a sim world at the
  pose the autopilot reports, at the sim camera's frame rate and latency; with the stand-in,
  whose estimate is its truth, that is what a camera on it would see, and it also knows the
  ground truth (the pose each frame was rendered at, exact depth of any view), so the weight-free
  oracle depth of the default config can run over MAVLink too.

Both are :class:`~mononav_vehicles.crazyflie.camera_source.CameraThread` readers delivering
:class:`~mononav_vehicles.crazyflie.camera_source.CapturedFrame`.
"""

from __future__ import annotations

import threading
from typing import Callable, Optional

import numpy as np

from mononav_core.geometry import pose_2d

from ..crazyflie.camera_source import CameraThread, CapturedFrame, FrameSource
from ..crazyflie.errors import CrazyflieError
from ..ticker import Ticker
from .errors import MavlinkError
from .params import SimCameraParams


class CaptureSource(FrameSource):
    """An OpenCV capture; ``latency_s`` is subtracted from every arrival stamp."""

    def __init__(self, source, clock: Callable[[], float], width=None, height=None, latency_s: float = 0.0):
        super().__init__(source, lambda: clock() - latency_s, width, height)
        if isinstance(source, str) and "!" in source:
            self._is_file = False  # a GStreamer pipeline is a live stream

    def start(self) -> None:
        try:
            super().start()
        except CrazyflieError as exc:  # the shared reader's message names vehicle.camera_source already
            raise MavlinkError(str(exc)) from None

    def wait_first(self, timeout_s: float) -> CapturedFrame:
        try:
            return super().wait_first(timeout_s)
        except CrazyflieError:
            raise MavlinkError(f"vehicle.camera_source {self.source!r} delivered no frame within {timeout_s:g} s "
                               "(is the camera streaming? try the URL in ffplay or the device in cheese)") from None


class SimRenderSource(CameraThread):
    """Renders ``params.world`` at ``pose_at(t)`` (T_world_body, our world) every frame period.

    ``T_simworld_world``: where our world (origin at takeoff, x along the takeoff heading) lies
    in the sim world: the world's start pose, so the vehicle takes off where the sim world
    starts."""

    def __init__(self, params: SimCameraParams, seed: int, clock: Callable[[], float],
                 pose_at: Callable[[float], Optional[np.ndarray]], T_body_camera: np.ndarray):
        from ..sim.render import Renderer
        from ..sim.scene import WorldScene
        from ..sim.worlds import build_world

        super().__init__()
        self.params = params
        seed = int(params.world.seed if params.world.seed is not None else seed)
        try:
            self.world = build_world(params.world, seed)
        except ValueError as exc:
            raise MavlinkError(f"vehicle.sim_camera.world: {exc}") from None
        self.camera = params.camera.camera()
        scale = params.camera.render_scale
        self._render_camera = (self.camera.scaled(max(8, round(self.camera.width * scale)),
                                                  max(8, round(self.camera.height * scale)))
                               if scale < 1 else self.camera)
        self._renderer = Renderer(WorldScene(self.world), params.world.texture, seed, 1)
        sx, sy = self.world.start_xy_m
        self.T_simworld_world = pose_2d(sx, sy, 0.0, self.world.start_yaw_rad)
        self._clock = clock
        self._pose_at = pose_at
        self._T_body_camera = np.asarray(T_body_camera, dtype=np.float64)
        self._period_s = 1.0 / params.camera.frame_rate_hz
        self._latency_s = params.camera.latency_s
        self._latest_T_world_body: Optional[np.ndarray] = None  # with _latest, under _lock
        self._render_lock = threading.Lock()  # the camera thread and render_depth share one renderer
        self.source = f"sim:{self.world.name}"

    def default_goal_world_m(self, height_m: float) -> Optional[np.ndarray]:
        """The sim world's goal in our world (None when the world has none)."""
        if self.params.world.goal_m is not None:
            goal_sim = np.array(self.params.world.goal_m, dtype=np.float64)
        elif self.world.default_goal_xy_m is not None:
            goal_sim = np.array([*self.world.default_goal_xy_m, height_m], dtype=np.float64)
        else:
            return None
        return (np.linalg.inv(self.T_simworld_world) @ np.append(goal_sim, 1.0))[:3]

    def start(self) -> None:
        self._start_thread(self._run, "MavlinkSimCamera")

    def _run(self) -> None:
        index = 0
        ticker = Ticker(self._period_s)
        try:
            while not self._stop.is_set():
                captured_s = self._clock()
                T_world_body = self._pose_at(captured_s)
                if T_world_body is not None:
                    T_sim_camera = self.T_simworld_world @ T_world_body @ self._T_body_camera
                    with self._render_lock:
                        image, _ = self._renderer.render_resized(self.camera, self._render_camera, T_sim_camera)
                    # Delivered latency_s after capture (or when rendered, if that took longer).
                    self._stop.wait(max(0.0, captured_s + self._latency_s - self._clock()))
                    with self._lock:
                        self._latest = CapturedFrame(image, captured_s, index)
                        self._latest_T_world_body = T_world_body
                    index += 1
                ticker.wait(self._stop)
        except Exception as exc:  # reported through the camera timeout with this reason
            self.error = f"{type(exc).__name__}: {exc}"
            self.ended = True

    def latest_with_pose(self) -> tuple[Optional[CapturedFrame], Optional[np.ndarray]]:
        """The newest frame and the body pose (our world) it was rendered at: its ground truth."""
        with self._lock:
            return self._latest, self._latest_T_world_body

    def render_depth(self, camera, T_world_camera: np.ndarray) -> np.ndarray:
        """Exact z-depth (HxW float32, NaN on no hit) of any camera at a pose in our world."""
        with self._render_lock:
            return self._renderer.depth(camera, self.T_simworld_world @ np.asarray(T_world_camera, dtype=np.float64))

    def wait_first(self, timeout_s: float) -> CapturedFrame:
        frame = self._first_frame(timeout_s)
        if frame is None:
            raise MavlinkError(f"vehicle.sim_camera rendered no frame within {timeout_s:g} s"
                               + (f": {self.error}" if self.error else ""))
        return frame

