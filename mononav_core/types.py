"""Runtime data of the pipeline: frozen dataclasses with shapes, dtypes and frames stated.

Pydantic is used only at the config boundary; these are plain containers passed between
plugins on the hot path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable, Optional

import numpy as np

from .camera import CameraModel, PinholeCamera
from .geometry import yaw_of

__all__ = ["VehicleState", "GroundTruth", "Frame", "Observation", "View", "DepthImage", "Setpoint", "Plan",
           "StopCode", "Stop", "Deadline", "StepEvents"]


@dataclass(frozen=True)
class VehicleState:
    """Vehicle state at ``time_s`` (vehicle clock: simulated or wall).

    ``T_world_body``: 4x4 body (FLU) -> world. For real vehicles and the simulator this is the
    *estimate* (odometry); ground truth travels separately in :class:`GroundTruth`.
    """

    time_s: float
    T_world_body: np.ndarray
    velocity_body_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rate_rad_s: float = 0.0
    battery_v: Optional[float] = None

    @property
    def position_m(self) -> np.ndarray:
        return self.T_world_body[:3, 3]

    @property
    def yaw_rad(self) -> float:
        return yaw_of(self.T_world_body)

    @property
    def height_m(self) -> float:
        return float(self.T_world_body[2, 3])


@dataclass(frozen=True)
class GroundTruth:
    """What only a simulator (or a dataset with ground truth) knows.

    Only plugins that declare ``requires = {"ground_truth"}`` (the oracle, evaluation) see it.
    ``render_depth(camera, T_world_camera)`` renders exact z-depth (HxW float32 metres, NaN
    where nothing is hit) for any camera at any true pose, so a view can get ground truth in
    its own intrinsics without resampling.
    """

    T_world_body: np.ndarray
    T_world_camera: np.ndarray
    depth_m: Optional[np.ndarray] = None  # HxW float32, z-depth in the frame's own camera
    render_depth: Optional[Callable[[CameraModel, np.ndarray], np.ndarray]] = None


@dataclass(frozen=True)
class Frame:
    """One camera image as the vehicle delivered it.

    ``image``: HxWx3 uint8 RGB in the vehicle camera ``camera`` (possibly distorted).
    ``T_world_camera``: estimated pose of the camera (optical RDF) at capture time.
    """

    image: np.ndarray
    camera: CameraModel
    timestamp_s: float
    T_world_camera: np.ndarray
    index: int = 0


@dataclass(frozen=True)
class Observation:
    """What ``Vehicle.observe()`` returns: the newest frame (None when no new frame) and state."""

    state: VehicleState
    frame: Optional[Frame] = None
    ground_truth: Optional[GroundTruth] = None


@dataclass(frozen=True)
class View:
    """A retargeted image the depth estimator sees.

    ``image``: HxWx3 uint8 RGB in ``camera`` (a pinhole camera, normally the estimator's).
    ``T_world_camera``: estimated pose of this *view* (= frame pose @ T_camera_view).
    ``T_camera_view``: the view's rotation relative to the physical camera.
    ``ground_truth_depth_m``: HxW float32 z-depth, present only for estimators and
    evaluators that declared they need ground truth and on vehicles that have it.
    """

    image: np.ndarray
    camera: PinholeCamera
    T_world_camera: np.ndarray
    timestamp_s: float
    T_camera_view: np.ndarray = field(default_factory=lambda: np.eye(4))
    view_index: int = 0
    frame_index: int = 0
    ground_truth_depth_m: Optional[np.ndarray] = None


@dataclass(frozen=True)
class DepthImage:
    """Metric depth: ``depth_m`` HxW float32 z-depth in metres, NaN = no estimate, in ``camera``."""

    depth_m: np.ndarray
    camera: PinholeCamera

    def __post_init__(self) -> None:
        d = self.depth_m
        if not isinstance(d, np.ndarray) or d.dtype != np.float32 or d.ndim != 2:
            raise ValueError(
                f"DepthImage.depth_m must be a 2-D float32 array, got {type(d).__name__} "
                f"{getattr(d, 'dtype', '')} {getattr(d, 'shape', '')}"
            )
        if d.shape != self.camera.shape:
            raise ValueError(f"DepthImage of shape {d.shape} does not match its camera {self.camera.shape}")

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.depth_m) & (self.depth_m > 0)

    @classmethod
    def invalid(cls, camera: PinholeCamera) -> "DepthImage":
        """An all-NaN image: 'no estimate anywhere' (e.g. a multi-view estimator's first frame)."""
        return cls(np.full(camera.shape, np.nan, dtype=np.float32), camera)


@dataclass(frozen=True)
class Setpoint:
    """A hover setpoint held for ``duration_s`` (the Crazyflie's ``send_hover_setpoint`` semantics).

    Body-frame forward and lateral (left) velocity, yaw rate (rad/s, counter-clockwise seen from
    above = turning left) and absolute height above the floor.
    """

    vx_m_s: float
    vy_m_s: float
    yaw_rate_rad_s: float
    height_m: float
    duration_s: float


@dataclass(frozen=True)
class Plan:
    """A time-parameterised command sequence and the path the planner expects it to fly.

    ``setpoints`` are flown in order, open loop. ``path_world_m``: (N, 3) expected positions
    (world frame), including any part that was checked but is not flown (see ``flown_points``).
    ``candidates``: optional (K, M, 3) paths the planner considered, with ``feasible`` (K,) bool,
    for plots and replay. ``info``: free-form numbers for logs (scores, chosen index).
    """

    setpoints: tuple[Setpoint, ...]
    path_world_m: np.ndarray
    flown_points: int = -1
    candidates: Optional[np.ndarray] = None
    feasible: Optional[np.ndarray] = None
    chosen_index: Optional[int] = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(sum(s.duration_s for s in self.setpoints))


class StopCode(str, Enum):
    """Why a planner (or the loop) stopped, machine-readable; modelled on Nav2's planner error
    codes (nav2_msgs ComputePathToPose: NO_VALID_PATH, START_OCCUPIED, GOAL_OCCUPIED, TIMEOUT, ...).
    Benchmarks count stops by these; the human ``reason`` says the rest."""

    # Planner answers.
    NO_VALID_PATH = "no_valid_path"  # every candidate / the search found nothing collision-free
    START_OCCUPIED = "start_occupied"  # the vehicle is within the clearance margin of an obstacle
    GOAL_OCCUPIED = "goal_occupied"  # the goal itself lies within the margin
    GOAL_UNSEEN = "goal_unseen"  # everything toward the goal is unobserved
    NO_PROGRESS = "no_progress"  # already at the reachable point closest to the goal
    TIMEOUT = "timeout"  # the planning budget or deadline ran out without a solution
    UNKNOWN = "unknown"  # a planner that gave no code
    # Loop endings that are not a planner's answer.
    RECOVERIES_EXHAUSTED = "recoveries_exhausted"  # the planner stopped and no recovery helped
    VEHICLE_LANDING = "vehicle_landing"  # the vehicle asked to land (battery, link, geofence)
    END_OF_RECORDING = "end_of_recording"
    REQUESTED = "requested"  # a hook asked the run to stop
    BLIND_FLIGHT = "blind_flight"  # watchdog: no valid depth for too long
    FROZEN_CLOCK = "frozen_clock"  # watchdog: the vehicle clock does not advance
    FROZEN_ODOMETRY = "frozen_odometry"  # watchdog: the pose estimate does not change while motion is commanded
    POSE_JUMP = "pose_jump"  # watchdog: the pose estimate jumped farther than the vehicle can move
    INVALID_SETPOINT = "invalid_setpoint"  # a planner's setpoint was not finite / not flyable
    COLLISION_MONITOR = "collision_monitor"  # the collision monitor stopped a setpoint (then the recoveries)


@dataclass(frozen=True)
class Stop:
    """The planner found no safe way: the vehicle hovers (and lands unless a recovery helps).

    ``reason`` says why for a person; ``code`` (:class:`StopCode`) says it for a program.
    """

    reason: str
    code: StopCode = StopCode.UNKNOWN
    candidates: Optional[np.ndarray] = None
    feasible: Optional[np.ndarray] = None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Deadline:
    """When a planner must answer, on ``time.perf_counter()`` (like Nav2's cancel checker).

    A planner that runs past it should return its best answer so far, or a Stop with
    ``StopCode.TIMEOUT``. ``Deadline.none()`` never expires."""

    at_s: float = float("inf")

    @classmethod
    def after(cls, seconds: float) -> "Deadline":
        import time

        return cls(time.perf_counter() + float(seconds))

    @classmethod
    def none(cls) -> "Deadline":
        return cls()

    def remaining_s(self) -> float:
        import time

        return self.at_s - time.perf_counter()

    def expired(self) -> bool:
        return self.remaining_s() <= 0.0


@dataclass(frozen=True)
class StepEvents:
    """What the vehicle reports after ``apply``: collisions and other episode-ending events."""

    collision: bool = False
    collision_point_world_m: Optional[np.ndarray] = None
    message: str = ""
    must_land: bool = False  # e.g. low battery, geofence, camera timeout
