"""The ``dataset`` vehicle: plays a recording (MonoNav layout, TUM RGB-D or a ROS bag) back.

Frames and poses come from files; setpoints are ignored (``commands_ignored``): every
``apply`` just moves on to the next recorded frame and its timestamp, and ``finished()``
turns True once the last frame has been observed and flown past. The vehicle clock is the
recording's time (starting at 0 s).

Ground truth: when the recording has depth *in the camera of the images played*, every
observation carries ``GroundTruth(depth_m=...)`` (``render_depth`` is None); the loop then puts
that depth into each view with ``Retargeter.remap_depth``. TUM depth is registered to the
colour camera, so TUM recordings have it, and so do ROS bags with a registered depth topic;
MonoNav recordings have it with ``images: kinect`` (the derived kinect-rgb-images /
kinect-depth-images pair, both in the Kinect camera).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional

import numpy as np
from pydantic import Field, model_validator

from mononav_core.camera import load_intrinsics_json
from mononav_core.config import ConfigPath
from mononav_core.datasets import read_recording
from mononav_core.datasets.rosbag import RosbagOptions
from mononav_core.errors import InputError
from mononav_core.frames import camera_mount
from mononav_core.geometry import invert
from mononav_core.interfaces import GROUND_TRUTH, PLAYBACK, Params, PlaybackRequest, Vehicle
from mononav_core.types import Frame, GroundTruth, Observation, Setpoint, StepEvents, VehicleState

from .mounted_camera import MountedCamera


class DatasetParams(Params):
    path: ConfigPath = Field(description="Recording folder (MonoNav layout or TUM RGB-D) or ROS bag, relative to the config file.")
    format: Literal["auto", "mononav", "tum", "rosbag"] = Field("auto", description="Layout; 'auto' looks at the folder.")
    lenient: bool = Field(False, description="Skip frames with missing or malformed files (with a warning) instead of failing.")
    images: Literal["raw", "kinect"] = Field(
        "raw",
        description="'raw': the recorded camera images; 'kinect': the images matching the recorded depth "
        "(MonoNav kinect-rgb-images; for TUM the same as raw).",
    )
    intrinsics: Optional[ConfigPath] = Field(None, description="An intrinsics.json overriding the recording's camera.")
    start: int = Field(0, ge=0, description="First frame played (position in the recording).")
    stop: Optional[int] = Field(None, ge=1, description="Play frames before this position (null: to the end).")
    stride: int = Field(1, ge=1, description="Play every stride-th frame.")
    frame_period_s: float = Field(0.1, gt=0, description="MonoNav recordings without timestamps: assumed frame spacing.")
    tum_max_difference_s: float = Field(0.02, gt=0, description="TUM: largest rgb/depth/pose timestamp difference to associate.")
    camera_pitch_down_deg: float = Field(
        0.0, ge=-90, le=90, description="Camera mount tilt (positive: looking down); body poses are derived from camera poses with it."
    )
    tum_world: Literal["first_camera", "tum"] = Field(
        "first_camera", description="TUM: re-anchor the world at the first camera (z = its up), or keep the mocap world."
    )
    ros: RosbagOptions = Field(default_factory=RosbagOptions, description="ROS bags: topics, pose source, world, time tolerance (docs/datasets.md).")

    @model_validator(mode="after")
    def _range(self):
        if self.stop is not None and self.stop <= self.start:
            raise ValueError(f"stop ({self.stop}) must be greater than start ({self.start})")
        return self


class DatasetVehicle(MountedCamera, Vehicle[DatasetParams]):
    """Plays recorded frames and poses; see the module docstring."""

    Params = DatasetParams
    provides = frozenset({PLAYBACK, GROUND_TRUTH})  # ground truth per instance: only with matching depth

    @classmethod
    def combination_test_params(cls):
        """A small generated recording with depth (written once to the temp folder)."""
        return {"path": str(synthetic_recording()), "images": "kinect"}

    @classmethod
    def playback_params(cls, request: PlaybackRequest) -> dict:
        """The core's dataset commands: play ``request.path``; with recorded depth, a MonoNav
        recording plays its kinect images (the camera its depth is in)."""
        out: dict = {"path": str(Path(request.path).resolve())}
        if request.format != "auto":
            out["format"] = request.format
        if request.lenient:
            out["lenient"] = True
        if request.stride:
            out["stride"] = int(request.stride)
        if request.max_frames:
            out["stop"] = int(request.max_frames)
        if request.recorded_depth:
            from mononav_core.datasets import detect_format

            fmt = request.format if request.format != "auto" else detect_format(request.path)
            if fmt == "mononav":
                out["images"] = "kinect"
        return out

    def playback_recording(self):
        return self.recording

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        p = self.params
        kwargs = {}
        if p.intrinsics is not None:
            try:
                # A file without size keys takes it from the recording's images (MonoNav, TUM).
                images = next((d for d in (Path(p.path) / "crazyflie-rgb-images", Path(p.path) / "rgb") if d.is_dir()), None)
                kwargs["camera"] = load_intrinsics_json(p.intrinsics, image_dir=images)
            except ValueError as exc:
                raise InputError(str(exc)) from None
        fmt = p.format
        if fmt == "auto":
            from mononav_core.datasets import detect_format

            fmt = detect_format(p.path)
        if fmt == "mononav":
            kwargs["frame_period_s"] = p.frame_period_s
        elif fmt == "rosbag":
            # The mount is the fallback when the bag's /tf_static does not give body -> camera.
            kwargs.update(options=p.ros, T_body_camera=camera_mount(np.radians(p.camera_pitch_down_deg)))
        else:
            kwargs.update(max_difference_s=p.tum_max_difference_s, world=p.tum_world)
        recording = read_recording(p.path, format=fmt, lenient=p.lenient, **kwargs)
        recording = recording.select(p.start, p.stop, p.stride)
        if not len(recording):
            raise InputError(f"{p.path}: no frames in the range start={p.start} stop={p.stop} stride={p.stride}")
        self.recording = recording
        if p.images == "kinect":
            missing = [f for f in recording.frames if f.depth_image_path is None]
            if missing:
                raise InputError(
                    f"{p.path}: images: kinect needs the recorded depth and its images for every frame; "
                    f"frame {missing[0].index} has none (run `mononav reconstruct` to derive them)"
                )
            self._camera = recording.depth_camera
        else:
            self._camera = recording.camera
        # Depth is ground truth for the played images only when it is in their camera.
        self._depth_matches = recording.has_depth and (p.images == "kinect" or recording.format in ("tum", "rosbag"))
        if not self._depth_matches:
            self.provides = frozenset({PLAYBACK})
        self._T_body_camera = camera_mount(np.radians(p.camera_pitch_down_deg))
        if recording.format == "rosbag":  # the mount the reader used (the bag's /tf_static when it has one)
            self._T_body_camera = np.asarray(recording.info["T_body_camera"], dtype=np.float64)
        self._T_camera_body = invert(self._T_body_camera)
        self._cursor = 0
        self._delivered = -1

    # -- properties --------------------------------------------------------------------------
    @property
    def is_simulated(self) -> bool:
        return True

    @property
    def commands_ignored(self) -> bool:
        return True

    @property
    def default_goal_world_m(self) -> Optional[np.ndarray]:
        """The recording's last body position: where the recorded flight went."""
        return self._T_world_body(len(self.recording) - 1)[:3, 3].copy()

    # -- playback -------------------------------------------------------------------------------
    def _T_world_body(self, i: int) -> np.ndarray:
        return self.recording.frames[i].T_world_camera @ self._T_camera_body

    def _state(self, i: int) -> VehicleState:
        frames = self.recording.frames
        T_world_body = self._T_world_body(i)
        velocity_body = np.zeros(3)
        yaw_rate = 0.0
        # Finite differences over the neighbouring frames give the recorded motion.
        j = i + 1 if i + 1 < len(frames) else i - 1
        if j >= 0 and j != i:
            dt = frames[j].timestamp_s - frames[i].timestamp_s
            if dt != 0:
                T_j = self._T_world_body(j)
                velocity_body = T_world_body[:3, :3].T @ (T_j[:3, 3] - T_world_body[:3, 3]) / dt
                R_rel = T_world_body[:3, :3].T @ T_j[:3, :3]
                yaw_rate = float(np.arctan2(R_rel[1, 0], R_rel[0, 0]) / dt)
        return VehicleState(
            time_s=float(frames[i].timestamp_s),
            T_world_body=T_world_body,
            velocity_body_m_s=velocity_body,
            yaw_rate_rad_s=yaw_rate,
        )

    def _current(self) -> int:
        return min(self._cursor, len(self.recording) - 1)

    def start(self) -> VehicleState:
        self._cursor = 0
        self._delivered = -1
        return self._state(0)

    def observe(self) -> Observation:
        i = self._current()
        state = self._state(i)
        if self._cursor >= len(self.recording) or self._delivered == i:
            return Observation(state=state)
        rec = self.recording.frames[i]
        use_kinect = self.params.images == "kinect"
        image = rec.load_depth_image() if use_kinect else rec.load_image()
        if image.shape[:2] != self._camera.shape:
            raise InputError(
                f"{rec.depth_image_path if use_kinect else rec.image_path}: image is "
                f"{image.shape[1]}x{image.shape[0]}, the camera is {self._camera.width}x{self._camera.height}"
            )
        frame = Frame(image=image, camera=self._camera, timestamp_s=rec.timestamp_s, T_world_camera=rec.T_world_camera, index=rec.index)
        ground_truth = None
        if self._depth_matches and rec.has_depth:
            depth = rec.load_depth()
            if depth.shape != self._camera.shape:
                raise InputError(f"{rec.depth_path}: depth is {depth.shape[1]}x{depth.shape[0]}, the camera is {self._camera.width}x{self._camera.height}")
            ground_truth = GroundTruth(T_world_body=state.T_world_body, T_world_camera=rec.T_world_camera, depth_m=depth)
        self._delivered = i
        return Observation(state=state, frame=frame, ground_truth=ground_truth)

    def apply(self, setpoint: Setpoint) -> StepEvents:
        """Ignores the setpoint and moves on to the next recorded frame."""
        if self._cursor < len(self.recording):
            self._cursor += 1
        return StepEvents()

    def hover(self, duration_s: float = 0.5) -> None:
        """Nothing to hold: a recording's motion does not depend on commands."""

    def land(self) -> None:
        """Nothing to land: the recording simply ends."""

    def clock_s(self) -> float:
        return float(self.recording.frames[self._current()].timestamp_s)

    def true_state(self) -> Optional[VehicleState]:
        # TUM poses come from motion capture: ground truth. MonoNav poses are the vehicle's estimate,
        # and so are a bag's unless its options say they come from motion capture.
        truth = self.recording.format == "tum" or self.recording.info.get("pose_is_ground_truth", False)
        return self._state(self._current()) if truth else None

    def finished(self) -> bool:
        return self._cursor >= len(self.recording)

    @property
    def frames_played(self) -> int:
        return self._delivered + 1


def synthetic_recording(folder: Optional[Path] = None, frames: int = 12) -> Path:
    """A generated MonoNav-layout recording, geometrically consistent: a level camera flying
    diagonally (0.2 m forward, 0.1 m left per frame) towards a textured wall 4 m ahead, each
    image ray-traced onto the wall, with exact kinect depth (for the combination tests)."""
    import os
    import shutil
    import tempfile

    import cv2

    from mononav_core.camera import PinholeCamera
    from mononav_core.datasets.mononav import MonoNavWriter
    from mononav_core.frames import T_BODY_CAMERA_FORWARD
    from mononav_core.geometry import pose_2d

    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir()) / f"mononav-synthetic-recording-v3-{frames}"
    if (folder / "complete").exists():
        return folder
    # Written aside and renamed, so parallel test workers never read a half-written folder.
    staging = folder.with_name(f"{folder.name}.tmp{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    camera = PinholeCamera(128, 96, 105.0, 105.0, 63.5, 47.5)  # the Kinect camera at 1/5 size
    wall_x_m, texels_per_m = 4.0, 64.0
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.integers(0, 255, (768, 768, 3)).astype(np.uint8), (0, 0), 1.5)
    writer = MonoNavWriter(staging)
    writer.write_intrinsics(camera)
    rays = camera.ray_directions()
    for i in range(frames):
        T_world_camera = pose_2d(0.2 * i, 0.1 * i, 1.0, 0.0) @ T_BODY_CAMERA_FORWARD
        R, c = T_world_camera[:3, :3], T_world_camera[:3, 3]
        d_world = rays @ R.T
        t = (wall_x_m - c[0]) / d_world[..., 0]
        hit = c + d_world * t[..., None]
        # Wall texture coordinates: y (left) and z (up), centred on the texture image.
        u = (384 - hit[..., 1] * texels_per_m).astype(np.float32)
        v = (384 - (hit[..., 2] - 1.0) * texels_per_m).astype(np.float32)
        image = cv2.remap(texture, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        depth = np.full(camera.shape, wall_x_m - c[0], np.float32)  # fronto-parallel wall: constant z
        writer.write_frame(i, image, T_world_camera, timestamp_s=0.25 * i)
        writer.write_kinect(i, image, depth, camera=camera)
    (staging / "complete").write_text("ok\n")
    try:
        os.rename(staging, folder)
    except OSError:  # another process finished first
        shutil.rmtree(staging, ignore_errors=True)
    return folder
