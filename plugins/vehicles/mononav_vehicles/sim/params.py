"""Config parameters of the simulator vehicle (``vehicle: {type: sim, ...}``).

Nested sections: ``world`` (the scene), ``camera`` (intrinsics, rate, latency, artifacts),
``dynamics`` (the hover-setpoint response), ``odometry`` (the drift of the estimate). The
numbers chosen as defaults and their sources are listed in docs/simulator.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

from pydantic import ConfigDict, Field, ValidationInfo, field_validator, model_validator

from mononav_core.camera import CameraModel, PinholeCamera, camera_from_dict, camera_from_spec, load_intrinsics_json
from mononav_core.config import ConfigPath
from mononav_core.interfaces import Params

from .faults import SimFault

WORLD_FAMILIES = (
    "straight-hallway",
    "t-intersection",
    "left-turn",
    "right-turn",
    "curved-hallway",
    "open-hall-columns",
    "dead-end",
)
MESH_SUFFIXES = (".ply", ".obj", ".stl")

XY = Annotated[list[float], Field(min_length=2, max_length=2)]

# Resource bounds (issue 14, D4): past these a config asks for gigabytes or hours, not a flight.
MAX_WORLD_EXTENT_M = 1000.0  # a building floor; also keeps float32 vertices exact to ~0.1 mm
MAX_WORLD_POSITION_M = 10 * MAX_WORLD_EXTENT_M  # start / goal coordinates (a mesh need not be centred)
MAX_CAMERA_PIXELS = 4096  # per side of the simulated camera
MAX_OBSTACLES = 1000
# The walls' thickness: the thinnest feature of a generated world (random obstacles are >= 0.3 m).
THIN_FEATURE_M = 0.1


class SimSection(Params):
    """Base of the simulator's parameter models: every float must be finite (a NaN obstacle
    coordinate would silently drop the obstacle)."""

    model_config = ConfigDict(allow_inf_nan=False)


def _finite(values, name: str):
    if not all(math.isfinite(float(v)) for v in values):
        raise ValueError(f"{name} must be finite numbers")
    return [float(v) for v in values]


class BoxObstacle(SimSection):
    """A box standing on the floor (a cabinet, a crate)."""

    kind: Literal["box"]
    center_xy_m: XY
    size_m: Annotated[list[float], Field(min_length=3, max_length=3)] = Field(
        [0.5, 0.5, 1.0], description="[length, width, height] before the yaw rotation."
    )
    yaw_deg: float = 0.0
    bottom_m: float = Field(0.0, ge=0, description="Height of the box's underside (0: on the floor).")

    @field_validator("size_m")
    @classmethod
    def _positive(cls, v):
        if not all(s > 0 for s in v):
            raise ValueError("box sizes must be positive [length, width, height] in metres")
        return _finite(v, "size_m")


class ColumnObstacle(SimSection):
    """A floor-to-ceiling round column."""

    kind: Literal["column"]
    center_xy_m: XY
    radius_m: float = Field(0.2, gt=0)


class DoorFrameObstacle(SimSection):
    """A door frame across a hallway: two posts and a lintel around an opening."""

    kind: Literal["door-frame"]
    center_xy_m: XY
    yaw_deg: float = Field(0.0, description="Direction of travel through the door (0: along world x).")
    opening_width_m: float = Field(0.9, gt=0)
    opening_height_m: float = Field(2.0, gt=0)
    span_m: Optional[float] = Field(None, gt=0, description="Total width of the wall the door is in (default: the hallway width).")
    depth_m: float = Field(0.12, gt=0, description="Thickness of the frame along the direction of travel.")


Obstacle = Annotated[Union[BoxObstacle, ColumnObstacle, DoorFrameObstacle], Field(discriminator="kind")]


class AppearanceParams(SimSection):
    """``vehicle.world.appearance``: randomised worlds (off by default: the fixed look and shapes).

    On, each world seed draws its own textures, colours and lighting (sim/appearance.py) and,
    with ``shapes``, its own hallway width and height and obstacles (sim/worlds.py); the ranges
    are in docs/simulator.md. For training data (seeds 0-999) and held-out evaluation (1000 up).
    """

    randomize: bool = Field(False, description="Draw the world's look (and shapes) from its seed.")
    shapes: bool = Field(
        True, description="With randomize: also draw width_m, height_m and the random boxes, columns and door frames "
        "(replacing world.width_m, height_m, random_obstacles; explicit obstacles stay)."
    )
    seed: Optional[int] = Field(None, ge=0, description="Seed of the draw (default: the world seed).")


class WorldParams(SimSection):
    """``vehicle.world``: a procedural family or a mesh file."""

    family: Literal[WORLD_FAMILIES] = Field("t-intersection", description="Procedural world family.")
    mesh_path: Optional[ConfigPath] = Field(None, description="A PLY/OBJ/STL mesh used as the world instead of a family.")
    mesh_up_axis: Literal["z", "y"] = Field("z", description="Up axis of the mesh file (many OBJ exports are y-up).")
    width_m: float = Field(2.5, gt=0, le=MAX_WORLD_EXTENT_M, description="Hallway width (the paper's hallways: 2.5 m).")
    length_m: Optional[float] = Field(None, gt=0, le=MAX_WORLD_EXTENT_M, description="Main corridor length from the start (default per family).")
    branch_length_m: float = Field(6.5, gt=0, le=MAX_WORLD_EXTENT_M, description="Length of the side arms of turns and T-intersections.")
    height_m: float = Field(2.6, gt=0, le=100.0, description="Floor to ceiling.")
    curve_radius_m: float = Field(6.0, gt=0, le=MAX_WORLD_EXTENT_M, description="Centre-line radius of the curved hallway.")
    curve_angle_deg: float = Field(90.0, gt=0, le=270, description="How far the curved hallway turns (left).")
    hall_size_m: XY = Field([16.0, 14.0], description="[length, width] of the open hall.")
    columns: int = Field(10, ge=0, le=MAX_OBSTACLES, description="Number of seeded columns in the open hall.")
    column_radius_m: float = Field(0.2, gt=0)
    obstacles: list[Obstacle] = Field([], max_length=MAX_OBSTACLES, description="Explicit obstacles (box, column, door-frame).")
    random_obstacles: int = Field(0, ge=0, le=MAX_OBSTACLES, description="Seeded random boxes/columns along the main corridor.")
    obstacle_passage_m: float = Field(
        1.3, gt=0,
        description="Free width kept beside every random obstacle: at least 2 c + 2 body radii for the planner's c "
        "(1.14 m for the paper-hardware c = 0.5 m); obstacles that cannot leave it are not placed.",
    )
    mirror: bool = Field(False, description="Mirror the world left-right (y -> -y).")
    start_xy_m: Optional[XY] = Field(None, description="Start position (default: the family's, or [0, 0] for a mesh).")
    start_yaw_deg: float = 0.0
    goal_m: Optional[Annotated[list[float], Field(min_length=3, max_length=3)]] = Field(
        None, description="Override the world's default goal (the run config's run.goal_m wins over both)."
    )
    texture: Literal["textured", "white-walls"] = Field("textured", description="Surface look; white-walls is low texture.")
    seed: Optional[int] = Field(None, ge=0, description="World seed (default: the run seed).")
    appearance: AppearanceParams = AppearanceParams()

    @field_validator("hall_size_m")
    @classmethod
    def _hall(cls, v):
        if not all(0 < s <= MAX_WORLD_EXTENT_M for s in v):
            raise ValueError(f"hall size must be positive [length, width] in metres, at most {MAX_WORLD_EXTENT_M:g}")
        return _finite(v, "hall_size_m")

    @field_validator("start_xy_m", "goal_m")
    @classmethod
    def _finite_xy(cls, v):
        if v is None:
            return None
        v = _finite(v, "position")
        if not all(abs(x) <= MAX_WORLD_POSITION_M for x in v):  # 1e300 overflowed the float32 scene queries
            raise ValueError(f"each coordinate must be within +-{MAX_WORLD_POSITION_M:g} m (no world reaches farther)")
        return v

    @field_validator("mesh_path")
    @classmethod
    def _mesh(cls, v: Optional[Path]):
        if v is None:
            return v
        if v.suffix.lower() not in MESH_SUFFIXES:
            raise ValueError(f"{v}: expected a triangle mesh file ending in {', '.join(MESH_SUFFIXES)}")
        if not v.is_file():
            raise ValueError(f"{v}: mesh file not found")
        return v


class ArtifactParams(SimSection):
    """Analog video-link artifacts (the paper names them as the cause of phantom obstacles)."""

    noise_std: float = Field(2.0, ge=0, description="Gaussian pixel noise (0-255 units); mild sensor noise by default.")
    blobs_per_frame: float = Field(0.0, ge=0, description="Mean number of discoloured blobs per frame (Poisson).")
    blob_radius_px: Annotated[list[float], Field(min_length=2, max_length=2)] = [15.0, 70.0]
    overexposure_probability: float = Field(0.0, ge=0, le=1, description="Chance that a frame is overexposed.")
    overexposure_gain: float = Field(2.2, ge=1, description="Brightness gain of an overexposed frame.")
    line_glitch_probability: float = Field(0.0, ge=0, le=1, description="Chance of a band of shifted lines (sync loss).")


def resolve_camera(spec, config_dir: Optional[Path] = None) -> CameraModel:
    """A camera from a name (``wolfwhoop-wt05``, ``kinect``), a dict, or an intrinsics.json path."""
    if isinstance(spec, PinholeCamera):
        return spec
    if isinstance(spec, dict):
        return camera_from_dict(spec)
    if isinstance(spec, str):
        if spec.endswith(".json"):
            p = Path(spec).expanduser()
            if not p.is_absolute() and config_dir is not None:
                p = Path(config_dir) / p
            return load_intrinsics_json(p)
        # Named cameras: the core's and those plugins contribute (wolfwhoop-wt05: this distribution's).
        return camera_from_spec(spec, "camera")
    raise ValueError(f"expected a camera name, dict or intrinsics.json path, got {type(spec).__name__}")


class CameraParams(SimSection):
    """``vehicle.camera``."""

    intrinsics: Union[str, dict] = Field(
        "wolfwhoop-wt05", description="Named camera, camera dict ({model: radtan, width: ...}) or intrinsics.json path."
    )
    render_scale: float = Field(
        0.5,
        gt=0,
        le=1,
        description=(
            "The RGB image is ray-cast at this fraction of the camera size, then bilinearly upsampled "
            "(0.5: 320x240 rays for a 640x480 camera, the soft look of an analog feed, 4x fewer rays); "
            "1: every camera pixel is ray-cast."
        ),
    )
    frame_rate_hz: float = Field(4.0, gt=0, le=120, description="Frames per second (the paper: 3-4 Hz).")
    latency_s: float = Field(0.12, ge=0, le=5, description="Capture-to-delivery delay (the paper measured 0.12 s).")
    pitch_down_deg: float = Field(0.0, ge=-90, le=90, description="Camera mount tilt (positive: looking down).")
    artifacts: ArtifactParams = ArtifactParams()

    @field_validator("intrinsics")
    @classmethod
    def _camera(cls, v, info: ValidationInfo):
        config_dir = (info.context or {}).get("config_dir")
        try:
            camera = resolve_camera(v, config_dir)
        except (TypeError, ValueError) as exc:
            raise ValueError(str(exc)) from None
        if max(camera.width, camera.height) > MAX_CAMERA_PIXELS:
            raise ValueError(f"camera {camera.width}x{camera.height} px is too large to simulate (at most {MAX_CAMERA_PIXELS} px a side)")
        if isinstance(v, str) and v.endswith(".json"):
            return camera.to_dict()  # store the numbers so the resolved config is self-contained
        return v

    def camera(self) -> CameraModel:
        return resolve_camera(self.intrinsics)


class DynamicsParams(SimSection):
    """``vehicle.dynamics``: first-order tracking of the hover setpoint, with limits.

    A time constant of 0 means the quantity follows its command within one physics step.
    """

    velocity_time_constant_s: float = Field(0.25, ge=0)
    yaw_rate_time_constant_s: float = Field(0.1, ge=0)
    height_time_constant_s: float = Field(0.35, ge=0)
    max_speed_m_s: float = Field(1.5, gt=0, description="Limit on the horizontal speed command.")
    max_yaw_rate_deg_s: float = Field(180.0, gt=0)
    max_vertical_speed_m_s: float = Field(0.6, gt=0)
    min_height_m: float = Field(0.1, ge=0)
    max_height_m: float = Field(2.5, gt=0)
    tilt_with_acceleration: bool = Field(True, description="Roll/pitch the body (and camera) as a quadrotor must to accelerate.")
    max_tilt_deg: float = Field(25.0, gt=0, le=60)


class OdometryParams(SimSection):
    """``vehicle.odometry``: drift of the reported pose (optical-flow + gyro style).

    Defaults drift about 3 % of the distance flown and a few degrees of yaw per minute; see
    docs/simulator.md. ``enabled: false`` reports the true pose.
    """

    enabled: bool = True
    velocity_scale_error_std: float = Field(0.03, ge=0, description="Per-run scale error of each flow velocity axis.")
    velocity_noise_density_m_s: float = Field(0.02, ge=0, description="White velocity noise, m/s per sqrt(Hz).")
    yaw_rate_bias_std_deg_s: float = Field(0.05, ge=0, description="Per-run gyro bias (deg/s).")
    yaw_rate_noise_density_deg_s: float = Field(0.1, ge=0, description="White yaw-rate noise, deg/s per sqrt(Hz).")
    height_noise_std_m: float = Field(0.005, ge=0, description="Range-sensor height noise per sample.")


class SimParams(SimSection):
    """``vehicle: {type: sim, ...}``."""

    world: WorldParams = WorldParams()
    camera: CameraParams = CameraParams()
    dynamics: DynamicsParams = DynamicsParams()
    odometry: OdometryParams = OdometryParams()
    body_radius_m: float = Field(0.07, gt=0, le=1.0, description="Collision sphere (Crazyflie 2.1 with propellers).")
    physics_step_s: float = Field(0.01, ge=1e-4, le=0.1, description="Integration step (>= 0.1 ms: finer costs time, not accuracy).")
    takeoff_height_m: float = Field(0.4, gt=0, description="Flight height after start() (the paper's goal height: 0.4 m).")
    ground_truth_block_px: Optional[Literal[1, 2, 4, 8, 16, 32]] = Field(
        None,
        description=(
            "Ground-truth depth of pinhole views (the oracle's) cast at the corners of blocks of this many pixels "
            "and interpolated where a block and its neighbours see one triangle (exact on planes, see "
            "sim/block_depth.py); every other pixel is cast. 1: cast every pixel. Default: 4 in generated worlds "
            f"whose obstacles are all at least {THIN_FEATURE_M} m across, else 1 (mesh worlds, thin obstacles: a "
            "feature thinner than a block can fall between its corners)."
        ),
    )

    def resolved_ground_truth_block_px(self) -> int:
        if self.ground_truth_block_px is not None:
            return self.ground_truth_block_px
        w = self.world
        if w.mesh_path is not None:
            return 1
        sizes = []
        for o in w.obstacles:
            if o.kind == "box":
                sizes.append(min(o.size_m))
            elif o.kind == "column":
                sizes.append(2 * o.radius_m)
            else:  # door-frame: its thickness, posts and lintel
                span = o.span_m if o.span_m is not None else w.width_m
                sizes += [o.depth_m, (span - o.opening_width_m) / 2]
                if w.height_m > o.opening_height_m:
                    sizes.append(w.height_m - o.opening_height_m)
        if w.family == "open-hall-columns":
            sizes.append(2 * w.column_radius_m)
        return 4 if min(sizes, default=THIN_FEATURE_M) >= THIN_FEATURE_M else 1

    faults: list[SimFault] = Field(
        [], max_length=100, description="Injected faults (camera stall, dropped frames, link loss, ...): see sim/faults.py."
    )

    @model_validator(mode="after")
    def _fits(self):
        r = self.body_radius_m
        w = self.world
        if w.mesh_path is None:
            if w.width_m <= 2 * r + 0.05:
                raise ValueError(f"world.width_m {w.width_m} m leaves no room for a body of radius {r} m")
            if not (r < self.takeoff_height_m < w.height_m - r):
                raise ValueError(
                    f"takeoff_height_m {self.takeoff_height_m} m must lie between the body radius {r} m and "
                    f"the ceiling minus it ({w.height_m - r:.2f} m)"
                )
        if self.dynamics.min_height_m >= self.dynamics.max_height_m:
            raise ValueError("dynamics.min_height_m must be below dynamics.max_height_m")
        odometry_faults = sorted({f.kind for f in self.faults if f.kind in ("pose_jump", "odometry_freeze")})
        if odometry_faults and not self.odometry.enabled:
            raise ValueError(f"faults {', '.join(odometry_faults)} act on the odometry: set odometry.enabled: true "
                             "(disabled odometry reports the true pose)")
        return self
