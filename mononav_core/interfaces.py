"""The four plugin kinds: depth estimators, map backends, planners, vehicles.

Every component class declares ``Params``, a pydantic model of its config parameters (unknown
keys forbidden), and is built as ``cls(params, context)``. Components may declare
capabilities they ``require`` and vehicles the ones they ``provide``; the loop and the
combination tests use them to refuse combinations that cannot work (e.g. the oracle depth
estimator needs ``ground_truth``, which only the simulator provides).
"""

from __future__ import annotations

import abc
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Generic, Optional, Sequence, TYPE_CHECKING, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict

from .camera import CameraModel, PinholeCamera
from .depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope

if TYPE_CHECKING:
    from .datasets.recording import Recording
from .types import Deadline, DepthImage, Observation, Plan, Setpoint, StepEvents, Stop, StopCode, VehicleState, View

__all__ = ["GROUND_TRUTH", "PLAYBACK", "PlaybackRequest", "Params", "Context", "P", "Component",
           "DepthEstimator", "MapBackend", "Planner", "RecoveryRequest", "Recovery", "Viewer",
           "SetpointLimits", "Vehicle"]

GROUND_TRUTH = "ground_truth"
# A vehicle that plays a recorded dataset back (``Vehicle.playback_params`` /
# ``Vehicle.playback_recording``); ``mononav reconstruct`` and ``replay`` use whichever
# installed vehicle provides it.
PLAYBACK = "playback"


@dataclass(frozen=True)
class PlaybackRequest:
    """What the core's dataset commands ask of a playback vehicle.

    ``path``: the recording folder; ``format``: "auto" or a layout name the vehicle knows;
    ``lenient``: skip unreadable frames; ``stride`` / ``max_frames``: frame selection (None: all);
    ``recorded_depth``: the recording's own depth will be fused, so play the images that match it.
    """

    path: Path
    format: str = "auto"
    lenient: bool = False
    stride: Optional[int] = None
    max_frames: Optional[int] = None
    recorded_depth: bool = False


class Params(BaseModel):
    """Base of every component's parameter model: unknown keys are errors, never ignored."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class Context:
    """What every component gets besides its params.

    ``seed``: the run's seed (derive your own RNG from it, never use global state).
    ``config_dir``: folder of the config file; relative paths in params resolve against it.
    ``output_dir``: the run folder when there is one.
    ``depth_envelope``: the run's depth estimator's declared error envelope (set for the map and
    the planner, which are built after the estimator; None before that).
    """

    seed: int = 0
    config_dir: Path = field(default_factory=Path.cwd)
    output_dir: Optional[Path] = None
    depth_envelope: Optional[DepthErrorEnvelope] = None

    def resolve_path(self, path: str | os.PathLike[str]) -> Path:
        p = Path(path).expanduser()
        return p if p.is_absolute() else (self.config_dir / p)

    def rng(self, salt: str) -> np.random.Generator:
        """A generator seeded from the run seed and a component-specific salt.

        The whole salt is hashed (BLAKE2b, 128 bits), so ``rng("planner-a")`` and
        ``rng("planner-b")`` are distinct streams, and the stream is the same in every process
        (no dependence on Python's randomised ``hash``)."""
        digest = hashlib.blake2b(str(salt).encode("utf-8"), digest_size=16).digest()
        words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
        return np.random.default_rng([int(self.seed), *words])


P = TypeVar("P", bound=BaseModel)


class Component(abc.ABC, Generic[P]):
    """Common base: parameters, capabilities, lifecycle.

    Generic in its params model, so ``class Creep(Planner[CreepParams])`` gives ``self.params``
    the type ``CreepParams`` without re-annotating it (plain ``class Creep(Planner)`` works too).
    """

    Params: ClassVar[type[BaseModel]] = Params
    params: P
    requires: ClassVar[frozenset[str]] = frozenset()
    provides: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params: Optional[P] = None, context: Optional[Context] = None) -> None:
        self.params = params if params is not None else self.Params()  # type: ignore[assignment]
        self.context = context if context is not None else Context()

    def close(self) -> None:
        """Release resources (devices, threads, files). Safe to call twice."""

    @classmethod
    def combination_test_params(cls) -> "dict[str, Any] | str":
        """Params for a short, hardware-free episode in the cross-plugin combination tests, or a
        string saying why this plugin cannot take part (needs a robot, downloaded weights, ...).
        The default, ``{}``, means the defaults work."""
        return {}


class DepthEstimator(Component[P]):
    """Turns a view into metric depth.

    ``input_camera``: the pinhole camera the estimator wants its views in (for a learned model,
    the camera its training data came from), or None to take the vehicle camera undistorted.
    ``history_frames``: how many earlier views of the same view slot ``estimate`` wants.
    """

    history_frames: ClassVar[int] = 0

    @property
    def input_camera(self) -> Optional[PinholeCamera]:
        return None

    @property
    def error_envelope(self) -> DepthErrorEnvelope:
        """How far this estimator's readings may be from the truth, and its output range
        (:mod:`mononav_core.depth_envelope`). Map carving and the collision monitor read it;
        override it with your estimator's measured figures (the default assumes a ZoeD_N-like
        network and says so in the run summary)."""
        return UNDECLARED_ENVELOPE

    @abc.abstractmethod
    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        """Metric z-depth of ``view`` in ``view.camera`` (NaN where there is no estimate)."""


class MapBackend(Component[P]):
    """A 3D map fused from depth images, answering planner queries in the world frame.

    ``clearance(points)`` is the distance (m) from each point to the nearest occupied cell,
    capped at ``max_clearance_m``; with ``unknown_policy == "occupied"`` unseen space counts as
    occupied. Query cost must not grow with the map size.
    """

    @property
    @abc.abstractmethod
    def max_clearance_m(self) -> float:
        """Largest clearance this map resolves; larger distances are reported as this value."""

    @property
    def unknown_policy(self) -> str:
        """'free' or 'occupied': how unseen space counts in ``clearance``."""
        return "free"

    @abc.abstractmethod
    def integrate(self, depth: DepthImage, T_world_camera: np.ndarray, color: Optional[np.ndarray] = None) -> None:
        """Fuse one depth image seen from ``T_world_camera``; invalid pixels are ignored."""

    @abc.abstractmethod
    def clearance(self, points_world_m: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N,) float64 distances to the nearest occupied cell (m)."""

    @abc.abstractmethod
    def known(self, points_world_m: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N,) bool: True where the space has been observed."""

    @abc.abstractmethod
    def occupied_points(self) -> np.ndarray:
        """(M, 3) world centres of the occupied cells."""

    @property
    def voxel_size_m(self) -> float:
        return 0.05

    @property
    def known_cell_m(self) -> Optional[float]:
        """Edge of the cubic world-aligned cells over which ``known()`` is constant (planners may
        then ask once per cell); None when ``known()`` varies continuously."""
        return None

    @abc.abstractmethod
    def save(self, path: Path) -> Path:
        """Write the backend's own file; returns the path written."""

    @classmethod
    @abc.abstractmethod
    def load(cls, path: Path, context: Optional[Context] = None) -> "MapBackend[Any]":
        """Read a file written by ``save``; queries on the result equal the saved map's."""

    @abc.abstractmethod
    def export_ply(self, folder: Path, stem: str = "map") -> list[Path]:
        """Write a PLY point cloud (and a mesh where the backend has one); returns the files."""

    def export_formats(self, folder: Path, stem: str = "map") -> list[Path]:
        """Write the map in other tools' formats (e.g. OctoMap's ``.bt``) into ``folder``; the run
        recorder saves them beside the PLY. Returns the files; default: none."""
        return []

    @abc.abstractmethod
    def stats(self) -> dict[str, Any]:
        """Statistics for the run summary: at least ``occupied_cells`` and ``bytes``."""


class Planner(Component[P]):
    """Chooses what to fly next.

    ``plan(state, goal, map)``: ``goal_world_m`` is a (3,) world point or None (undirected
    exploration). Returns a :class:`Plan` or a :class:`Stop` with the reason.
    """

    @abc.abstractmethod
    def plan(self, state: VehicleState, goal_world_m: Optional[np.ndarray], map: MapBackend[Any],
             deadline: Optional[Deadline] = None) -> Plan | Stop:
        """The next plan from ``state`` (estimated) using ``map``; answer before ``deadline``
        when one is given (the loop passes ``run.plan_deadline_s``; a planner whose signature has
        no ``deadline`` is called without it). One with ``admissible`` gets, from a collision-monitor
        stop until its blocked spell ends, ``admissible(setpoint) -> bool``: False for a first setpoint
        the monitor would stop; it then chooses among candidates whose first setpoint is admissible."""

    def straight_plan(self, state: VehicleState) -> Optional[Plan]:
        """A plan that flies straight ahead, used for the warm start; None when the planner has
        none (then a config asking for warm-start plans is refused before the run starts)."""
        return None

    @property
    def required_clearance_m(self) -> float:
        """The clearance the planner asks the map for (checked against ``map.max_clearance_m``)."""
        return 0.0


@dataclass(frozen=True)
class RecoveryRequest:
    """What a recovery is told when the planner stopped.

    ``stop``: the planner's answer (``stop.code`` says why). ``state``: estimated state now.
    ``flown_path_world_m``: (N, 3) estimated positions flown so far (known free space), oldest
    first. ``attempt``: how many times this recovery already ran since the planner last
    produced a plan (0 on the first call). ``tried``: names of the recoveries run so far in
    this blocked spell, in order. ``min_clearance_m``: the clearance the planner asks for.
    ``setpoint_limits``: the vehicle's :class:`SetpointLimits`; every setpoint of the answer must
    lie within them (the loop refuses one that does not and ends the episode as an error), so a
    long move is several setpoints of at most ``max_duration_s`` each.
    """

    state: VehicleState
    goal_world_m: Optional[np.ndarray]
    map: "MapBackend[Any]"
    stop: Stop
    flown_path_world_m: np.ndarray
    attempt: int = 0
    tried: tuple[str, ...] = ()
    min_clearance_m: float = 0.0
    setpoint_limits: "SetpointLimits" = field(default_factory=lambda: SetpointLimits())


class Recovery(Component[P]):
    """A behaviour the loop tries when the planner stops, before it lands (as Nav2's behaviour
    server: spin, back up, ...). Configured as an ordered list in the ``recoveries`` section.

    ``attempt(request)`` returns a :class:`Plan` to fly (its ``path_world_m`` checked against the
    map exactly as it will be flown, like any planner's), or None when it does not apply here or
    its attempts are used up; after the plan is flown the loop asks the planner again.
    """

    @abc.abstractmethod
    def attempt(self, request: RecoveryRequest) -> Optional[Plan]:
        """Setpoints that may unblock the planner, or None."""


class Viewer(Component[P]):
    """A visualiser for one run, selected by the config's ``viewer: {type: NAME, ...}`` section
    (or ``mononav run --viewer NAME[:MODE]``) from the entry-point group ``mononav.viewers``.

    It is a hook plugin with parameters: the runner builds it as ``cls(params, context)`` (with
    ``context.output_dir`` the run folder) and registers the instance with the run's plugin
    manager, so its methods marked with ``mononav_core.hooks.hookimpl`` receive the lifecycle
    hooks (``mononav_run_start``, ``mononav_frame_processed``, ...). ``close()`` is called after
    the run. Off when the section is absent: a run without a viewer pays nothing for it."""


@dataclass(frozen=True)
class SetpointLimits:
    """What a vehicle accepts; the loop refuses (or, with ``run.setpoint_limits: clamp``, clamps)
    any setpoint outside these before it reaches ``apply``. The defaults suit a small indoor
    multirotor; a vehicle declares its own through ``Vehicle.setpoint_limits``."""

    max_speed_m_s: float = 1.5  # horizontal, hypot(vx, vy)
    max_yaw_rate_rad_s: float = 2.5
    min_height_m: float = 0.1
    max_height_m: float = 3.0
    max_duration_s: float = 5.0


class Vehicle(Component[P]):
    """A robot (or simulator, or recording) that observes and flies setpoints.

    The loop calls: ``start()`` (connect, take off), then repeatedly ``observe()`` and
    ``apply(setpoint)``; ``hover()`` and ``land()`` at the end; ``close()`` always.
    ``apply`` returns once the setpoint has been flown for its duration on the vehicle's clock
    (simulated or wall). ``clock_s()`` is that clock.
    """

    @property
    @abc.abstractmethod
    def camera(self) -> CameraModel:
        """The vehicle camera model (the images ``observe`` returns)."""

    @property
    def T_body_camera(self) -> np.ndarray:
        from .frames import T_BODY_CAMERA_FORWARD

        return T_BODY_CAMERA_FORWARD

    @property
    def default_goal_world_m(self) -> Optional[np.ndarray]:
        """A goal the vehicle suggests (a simulated world's), used when the run config has none."""
        return None

    @property
    def is_simulated(self) -> bool:
        """True when ``clock_s`` is simulated (no wall-clock waiting)."""
        return False

    @property
    def autonomous(self) -> bool:
        """False while a human holds the vehicle (e.g. before the Crazyflie's 'g' key): the loop
        keeps sensing and mapping but neither plans nor spends its warm-start plans."""
        return True

    @property
    def setpoint_limits(self) -> SetpointLimits:
        """Bounds every setpoint must respect (checked by the loop, not by each vehicle)."""
        return SetpointLimits()

    @property
    def commands_ignored(self) -> bool:
        """True for playback vehicles whose motion does not depend on setpoints."""
        return False

    @property
    def sends_setpoints(self) -> bool:
        """False for a dry run (connected and streaming, the motors never commanded): commanded
        motion is then never flown, so the frozen-odometry watch does not apply."""
        return True

    @abc.abstractmethod
    def start(self) -> VehicleState:
        """Connect, take off to the flight height; returns the state after takeoff."""

    @abc.abstractmethod
    def observe(self) -> Observation:
        """The current state and the newest frame since the last call (``frame`` None if none)."""

    @abc.abstractmethod
    def apply(self, setpoint: Setpoint) -> StepEvents:
        """Fly ``setpoint`` for ``setpoint.duration_s``; report collisions and forced landings."""

    @abc.abstractmethod
    def hover(self, duration_s: float = 0.5) -> None:
        """Hold position."""

    @abc.abstractmethod
    def land(self) -> None:
        """Descend and stop the motors."""

    @abc.abstractmethod
    def clock_s(self) -> float:
        """Vehicle time in seconds."""

    def true_state(self) -> Optional[VehicleState]:
        """Ground-truth state (simulator only); None when the vehicle does not know it."""
        return None

    def ground_truth_summary(self) -> dict[str, Any]:
        """Evaluation figures only a vehicle with ground truth knows.

        Keys (all optional): ``min_true_clearance_m`` (true clearance of the body centre to the
        world along the flown path, float; ``min_clearance_m`` from vehicles written before the
        rename is still read), ``collision_point_world_m`` (list of 3 floats or None),
        ``true_distance_m`` (length of the true path).
        """
        return {}

    def validate_goal(self, goal_world_m: np.ndarray) -> None:
        """Raise ValueError with a clear message when the goal cannot be reached (e.g. inside a
        wall of a simulated world). Default: any goal is accepted."""

    def finished(self) -> bool:
        """True when the vehicle has nothing more to give (end of a recording)."""
        return False

    # -- playback (vehicles that provide PLAYBACK) ---------------------------------------------
    @classmethod
    def playback_params(cls, request: PlaybackRequest) -> dict[str, Any]:
        """Params (a config section body, without ``type``) that make this vehicle play
        ``request.path``. Only vehicles whose ``provides`` has :data:`PLAYBACK` implement it."""
        from .errors import PluginError

        why = ("declares it but does not implement playback_params" if PLAYBACK in cls.provides
               else f"does not provide {PLAYBACK!r}")
        raise PluginError(f"vehicle plugin {cls.__name__} cannot play recordings: it {why}")

    def playback_recording(self) -> "Optional[Recording]":
        """The recording being played (:class:`mononav_core.datasets.recording.Recording`), or
        None for a vehicle that does not play one."""
        return None
