"""The collision monitor: the last check between whoever commands (planner, recovery, warm
start) and the vehicle, on the newest depth in the camera's own frame, independent of the map's
fusion, the odometry and the planner (in the spirit of Nav2's collision monitor, which reads raw
sensor data between the controller and the robot).

Before each setpoint is flown, the body's swept volume over a horizon is checked:

- **The path** is the setpoint's own arc (constant body velocity and yaw rate: the motion model
  every planner checks, ``fly_setpoints`` in mononav_core.testing.planners), continued at the
  same command for the reaction time R = ``latency + stopping_time_s`` (or ``horizon_s``): what
  the vehicle covers before a newer frame could make it stop, plus its stopping distance. The
  reaction distance is taken at the larger of the commanded speed and the speed the body may
  still have (its estimated speed, and every speed commanded over the last ``stopping_time_s``:
  a lagging body is still on its way from them).
- **The body** is a vertical cylinder (``body_radius_m``, ``body_half_height_m``): the zones
  are its footprint widened by a margin, swept along the path in the body's height band (as
  Nav2's zones are polygons in the plane). The floor is not in the band; a sphere would take
  the floor readings that the depth envelope pulls toward the camera for obstacles.
- **Depth** (first source): the ``frames`` newest depth frames (at most ``max_frame_age_s``
  old; their union), each in its own camera frame. The body's motion since a frame was
  captured comes from the setpoints flown since (the same arcs), its tilt at capture from the
  frame's attitude; no odometry position is needed. With ``odometry_check`` the body is also
  placed by the odometry's short relative motion since the frame (which sees the velocity lag
  the commanded arcs ignore); a second placement only adds conflicts. A reading ``d`` stands
  for a surface anywhere from :func:`nearest_surface_m` to ``d * k`` along its pixel's ray:
  no nearer than ``d / k`` nor than the inverse of the estimator's near-field law (a near
  surface reads too far; the defaults are the oracle's zoedepth profile, docs/reliability.md
  says what they cover and what not).
- **The map** (second source): ``map.clearance`` along the same path (in the map's world frame).
  Outside the camera's field of view and beyond ``max_range_m`` only the map speaks.
- **What the camera cannot see**: a turning setpoint whose path leaves every recent frame's
  view within the horizon is slowed until the part it would fly before it could stop stays in
  view (never below ``min_scale``; the rest then relies on the map); one whose own arc leaves
  it is stopped. Straight and backward setpoints out of view rely on the map.

Actions: a **slowdown** scales the setpoint by s in (0, 1): (s vx, s vy, s yaw rate, height,
duration / s). Constant speed and yaw rate trace an arc fixed by its curvature (yaw rate /
speed) and its length (speed x duration); both are unchanged, so the scaled setpoint flies
exactly the arc that was checked (and that the planner checked), only slower, and the rest of
the plan still starts where the planner expects. A **stop** (no safe scale, or s below
``min_scale``) makes the loop hover; the first stop of a blocked spell asks the planner afresh,
a later one hands over to the recoveries, as after a planner Stop (``StopCode.COLLISION_MONITOR``).

One concept: :class:`CollisionMonitor` (settings, the per-frame obstacle sets, the check). The
geometry helpers (:func:`arc_poses`, :func:`segment_distances`, :func:`nearest_surface_m`) are
public for the tests.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from .depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope

from .types import Setpoint

__all__ = ["CollisionMonitorSettings", "MonitorDecision", "CollisionMonitor", "arc_poses", "segment_distances",
           "nearest_surface_m", "FrameObstacles", "describe_report", "SLOWDOWN", "STOP", "DepthLaw", "resolve_law"]

SLOWDOWN, STOP = "slowdown", "stop"
_MOVING_M_S = 1e-6  # slower than this a setpoint does not move the body: nothing to sweep
_TURNING_RAD_S = 1e-6


class CollisionMonitorSettings(BaseModel):
    """``run.collision_monitor:`` (``off`` / ``on`` or a mapping). On by default; off for replay
    and analysis (a vehicle that ignores commands turns it off by itself)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    enabled: bool = Field(True, description="Check every setpoint before it is flown (off: fly what is commanded).")
    body_radius_m: float = Field(
        0.1, gt=0, le=2.0, description="Horizontal radius of the body's footprint (the Crazyflie 2.1 with propellers: "
        "0.07 m, the simulator's body_radius_m; 3 cm more for its tilt and tracking).")
    body_half_height_m: float = Field(
        0.08, gt=0, le=2.0, description="Half the height of the band the body sweeps (the simulator's 0.07 m sphere "
        "and 1 cm); the zones are footprints in that band, as Nav2's polygons are in the plane.")
    stop_margin_m: float = Field(0.05, ge=0, le=2.0, description="Stop zone: the body swept over the horizon, this much wider.")
    slowdown_margin_m: float = Field(0.15, ge=0, le=2.0, description="Slowdown zone: the body swept over the horizon "
                                     "plus slowdown_distance_m, this much wider (>= stop_margin_m).")
    slowdown_distance_m: float = Field(0.25, ge=0, le=5.0, description="How much farther than the stop horizon the slowdown zone reaches.")
    slowdown_scale: float = Field(0.5, gt=0, le=1.0, description="Setpoint scale in the slowdown zone.")
    min_scale: float = Field(0.2, gt=0, le=1.0, description="A setpoint that would need a smaller scale is a stop.")
    stopping_time_s: float = Field(
        0.5, ge=0, le=10.0, description="Time to stop, as a distance: speed x this (the simulator's first-order "
        "velocity lag, 0.25 s, coasts speed x 0.25 s; twice that for a real airframe).")
    latency_s: Optional[float] = Field(
        None, ge=0, le=5.0, description="Capture-to-check delay of a depth frame; null: the newest frames' measured age "
        "when they were fused.")
    horizon_s: Optional[float] = Field(
        None, gt=0, le=10.0, description="Reaction time checked beyond a setpoint's own duration; null: latency + stopping_time_s.")
    depth_sigmas: float = Field(
        4.0, gt=0, le=20.0, description="How many standard deviations of the estimator's declared log-depth error "
        "(its error_envelope) a reading's admissible depths cover: k = exp(depth_sigmas x log_sigma) (the oracle's "
        "zoedepth profile: 4 x 0.172 gives k 1.99).")
    depth_near_factor: Optional[float] = Field(
        None, ge=1.0, le=20.0, description="k set by hand (null: from the estimator's envelope and depth_sigmas): a "
        "reading d stands for a surface no farther than d * k and no nearer than d / k, nor nearer than the inverse "
        "of the estimator's near-field law (below) allows.")
    depth_near_knee_m: Optional[float] = Field(
        None, ge=0.0, le=100.0, description="Near-field law set by hand (null: the estimator's declared one): a "
        "surface nearer than this knee reads too far, at knee (g / knee)^exponent, at most max_factor * g (the "
        "oracle's zoedepth profile, fitted to ZoeD_N: 2.01 m, 0.353, 3.41); 0: none.")
    depth_near_exponent: Optional[float] = Field(None, gt=0.0, le=1.0, description="Near-field law exponent (1: none; null: declared).")
    depth_near_max_factor: Optional[float] = Field(None, ge=1.0, le=100.0, description="Near-field law: at most this many times too far (null: declared).")
    depth_law_margin: float = Field(
        1.0, ge=1.0, le=20.0, description="The near-field law is inverted for readings up to this factor too far "
        "(1: the law's mean; each 0.1 costs a 0.28 factor of nearness below the knee).")
    max_range_m: float = Field(4.0, gt=0, le=100.0, description="Readings beyond this are not used (the map covers that space).")
    frames: int = Field(6, ge=1, le=32, description="How many of the newest depth frames are checked (their union: a frame that misses a near wall, as a network does when the wall fills the view, is covered by the others).")
    max_frame_age_s: float = Field(1.5, gt=0, le=10.0, description="Older frames are dropped (the motion since them is not trusted).")
    block_angle_rad: float = Field(
        0.008, ge=0, le=0.1, description="Pixels are reduced to blocks of about this angular size (min / max depth per "
        "block, the block's spread added to the distance bound); 0: every pixel.")
    sample_spacing_m: float = Field(0.02, gt=0, le=0.5, description="Path samples this far apart (half of it is added to the margins).")
    use_map: bool = Field(True, description="Also check map.clearance along the path (the second source).")
    slow_unseen_turns: bool = Field(True, description="Slow a turning setpoint whose path leaves what the recent frames saw.")
    odometry_check: bool = Field(
        True, description="Also place the body by the odometry's relative motion since each frame, beside the commanded "
        "arcs (these ignore the velocity lag); a second placement can only add conflicts, never remove one.")
    hover_s: float = Field(0.5, gt=0, le=10.0, description="Hover this long after a stop, before the recoveries.")

    @model_validator(mode="before")
    @classmethod
    def _words(cls, value):
        # `collision_monitor: off` (YAML reads it as False) / `on` / true / false / a mapping.
        if isinstance(value, bool):
            return {"enabled": value}
        if isinstance(value, str) and value.strip().lower() in ("on", "off"):
            return {"enabled": value.strip().lower() == "on"}
        if value is None or isinstance(value, (str, int, float, list)):
            raise ValueError("expected on, off or a mapping of settings")
        return value

    @model_validator(mode="after")
    def _zones_nest(self):
        if self.slowdown_margin_m < self.stop_margin_m:
            raise ValueError(f"slowdown_margin_m ({self.slowdown_margin_m}) must be >= stop_margin_m ({self.stop_margin_m}): "
                             "the slowdown zone contains the stop zone")
        return self


@dataclass(frozen=True)
class MonitorDecision:
    """What the monitor made of one setpoint: ``setpoint`` is what to fly (the input when
    ``zone`` is None), ``zone`` None / "slowdown" / "stop", ``scale`` the applied factor,
    ``source`` what limited it ("depth", "map", "unseen", "duration"), ``free_m`` the path
    length (m) clear before the first conflict (None: the whole horizon was clear)."""

    setpoint: Setpoint
    zone: Optional[str] = None
    scale: float = 1.0
    source: str = ""
    free_m: Optional[float] = None
    reason: str = ""


# -- geometry ------------------------------------------------------------------------------------
def arc_poses(vx_m_s: float, vy_m_s: float, yaw_rate_rad_s: float, t_s: np.ndarray) -> np.ndarray:
    """(N, 3) x, y, yaw after ``t_s`` under constant body velocity and yaw rate from the origin
    heading +x (closed form of the arc ``fly_setpoints`` integrates)."""
    t = np.asarray(t_s, dtype=np.float64)
    r = float(yaw_rate_rad_s)
    if abs(r) < 1e-9:
        return np.stack([vx_m_s * t, vy_m_s * t, np.zeros_like(t)], axis=-1)
    s, c = np.sin(r * t), np.cos(r * t)
    x = (vx_m_s * s + vy_m_s * (c - 1.0)) / r
    y = (vx_m_s * (1.0 - c) + vy_m_s * s) / r
    return np.stack([x, y, r * t], axis=-1)


def _wrap(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) pose ``a`` then ``b`` (b expressed in a's frame); poses are (x, y, yaw)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def segment_distances(points: np.ndarray, near: np.ndarray, far: np.ndarray, inflation: np.ndarray,
                      half_height_m: float) -> np.ndarray:
    """(M,) lower bounds of the horizontal distance from each of ``points`` (M, 3; level frame,
    z up) to the parts of the segments ``near[k]`` -> ``far[k]`` (N, 3; where reading k allows a
    surface) that lie within ``half_height_m`` of the points' heights (the band of heights
    spanned by the points, widened by ``half_height_m`` and each segment's ``inflation``, the
    bound on how far the block's pixels lie from its ray); the inflation is then subtracted.
    ``inf`` where no segment reaches the band."""
    out = np.full(len(points), np.inf)
    if len(near) == 0 or len(points) == 0:
        return out
    lo = float(points[:, 2].min()) - half_height_m - inflation
    hi = float(points[:, 2].max()) + half_height_m + inflation
    dz = far[:, 2] - near[:, 2]
    flat = np.abs(dz) < 1e-12
    safe = np.where(flat, 1.0, dz)
    ta, tb = (lo - near[:, 2]) / safe, (hi - near[:, 2]) / safe
    t_min, t_max = np.minimum(ta, tb), np.maximum(ta, tb)
    # A level segment is in the band or not at all; a sloped one over the part whose heights are in it.
    keep = np.where(flat, (near[:, 2] >= lo) & (near[:, 2] <= hi), (t_max >= 0.0) & (t_min <= 1.0))
    t0 = np.where(flat, 0.0, np.clip(t_min, 0.0, 1.0))
    t1 = np.where(flat, 1.0, np.clip(t_max, 0.0, 1.0))
    if not np.any(keep):
        return out
    a = near[keep, :2] + t0[keep, None] * (far[keep, :2] - near[keep, :2])
    b = near[keep, :2] + t1[keep, None] * (far[keep, :2] - near[keep, :2])
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    p = points[:, None, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(L2 > 0, np.einsum("mnk,nk->mn", p - a[None], ab) / L2, 0.0)
    u = np.clip(np.nan_to_num(u), 0.0, 1.0)
    diff = p - (a[None] + u[..., None] * ab[None])
    d = np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)) - inflation[keep]
    return d.min(axis=1)


@dataclass
class FrameObstacles:
    """One view of one depth frame, reduced for the check (all in that view's camera frame).

    ``T_level_view``: 4x4, the view camera in the level body frame at capture (roll and pitch
    from the frame's attitude, heading 0, origin the body). ``near`` / ``far`` (N, 3): the ends
    of each block's admissible surface segment (depths z_lo, z_hi along its ray) in that level
    frame, ``inflation`` the distance bound's allowance; ``seen`` the (bh, bw) blocks with a
    valid reading in range (what the camera checked)."""

    time_s: float
    height_m: float
    T_level_view: np.ndarray
    camera: object
    block_px: int
    near: np.ndarray
    far: np.ndarray
    inflation: np.ndarray
    seen: np.ndarray
    frame_index: int = 0
    pose_xyyaw: Optional[tuple] = None  # the estimated body pose at capture (world x, y, yaw), for odometry_check

    def __post_init__(self):
        # Bounds of each segment (widened by its inflation), for the cheap pre-selection of a check.
        i = self.inflation[:, None]
        self.box_lo = np.minimum(self.near, self.far) - i
        self.box_hi = np.maximum(self.near, self.far) + i
        self.T_view_level = np.linalg.inv(self.T_level_view)

    def candidates(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices of the segments whose bounds meet the box ``lo`` .. ``hi`` (3,)."""
        b0, b1 = self.box_lo, self.box_hi
        keep = ((b1[:, 0] >= lo[0]) & (b0[:, 0] <= hi[0]) & (b1[:, 1] >= lo[1]) & (b0[:, 1] <= hi[1])
                & (b1[:, 2] >= lo[2]) & (b0[:, 2] <= hi[2]))
        return np.flatnonzero(keep)


def _block_reduce(values: np.ndarray, block: int, how, pad: float) -> np.ndarray:
    """``how`` (np.minimum, np.maximum, np.add) over block x block tiles; the last row and
    column of tiles are padded with ``pad`` (a value that does not change the answer)."""
    h, w = values.shape
    if block == 1:
        return values
    H, W = -(-h // block) * block, -(-w // block) * block
    padded = np.full((H, W), pad, dtype=values.dtype)
    padded[:h, :w] = values
    # One strided view per offset in the tile, combined elementwise (much faster than a
    # reduction over two axes of a reshaped array).
    out = padded[0::block, 0::block].copy()
    for i in range(block):
        for j in range(block):
            if i or j:
                how(out, padded[i::block, j::block], out=out)
    return out


def nearest_surface_m(reading_m, k: float, knee_m: float = 0.0, exponent: float = 1.0, max_factor: float = 1.0):
    """The nearest true depth a reading allows: the estimator reads a surface at g as
    s * law(g) with law(g) = knee (g / knee)^exponent below the knee (at most max_factor * g) and g
    beyond it, and a scale error s <= k; so g >= max(law^-1(d / k), d / (k max_factor))."""
    q = np.asarray(reading_m, dtype=np.float64) / k
    if knee_m <= 0 or exponent >= 1.0:
        return q
    with np.errstate(invalid="ignore"):
        inverse = np.where(q < knee_m, knee_m * (np.minimum(q, knee_m) / knee_m) ** (1.0 / exponent), q)
    return np.maximum(inverse, q / max_factor)


def reduce_view(depth_m: np.ndarray, camera, k: float, max_range_m: float, block_angle_rad: float,
                knee_m: float = 0.0, exponent: float = 1.0, max_factor: float = 1.0, law_margin: float = 1.0):
    """(block_px, rays, z_lo, z_hi, inflation, seen) of one depth image (see FrameObstacles)."""
    d = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0)
    block = max(1, int(block_angle_rad * min(camera.fx, camera.fy)))
    dmin = _block_reduce(np.where(ok, d, np.inf), block, np.minimum, np.inf)
    dmax = _block_reduce(np.where(ok, d, -np.inf), block, np.maximum, -np.inf)
    # A block is seen when every pixel of it has a reading (a pixel without one could hide anything).
    missing = _block_reduce((~ok).astype(np.int32), block, np.add, 0)
    dmin[~np.isfinite(dmin)] = np.nan  # no reading in the block
    h, w = d.shape
    bh, bw = dmin.shape
    # Block centre on the pixel grid (a partial last block: the centre of its real pixels).
    u0 = np.arange(bw) * block
    v0 = np.arange(bh) * block
    uc = u0 + (np.minimum(block, w - u0) - 1) / 2.0
    vc = v0 + (np.minimum(block, h - v0) - 1) / 2.0
    seen = np.isfinite(dmin) & (missing == 0)
    # Obstacles: every reading whose admissible surface can begin within max_range_m (a reading
    # beyond it may stand for a surface nearer than it: it counts while d / k is in range).
    lo_all = np.minimum(dmin / k, nearest_surface_m(dmin, law_margin, knee_m, exponent, max_factor))
    vv, uu = np.nonzero(np.isfinite(dmin) & (lo_all <= max_range_m))
    rays = np.stack([(uc[uu] - camera.cx) / camera.fx, (vc[vv] - camera.cy) / camera.fy, np.ones(len(uu))], axis=-1)
    # Every pixel centre of a block lies within (block - 1) / 2 px of its centre in u and v:
    # its ray at depth z is within z * beta of the block ray at z.
    half = (block - 1) / 2.0
    beta = math.hypot(half / camera.fx, half / camera.fy)
    z_lo = lo_all[vv, uu]
    z_hi = dmax[vv, uu] * k
    return block, rays, z_lo, z_hi, z_hi * beta, seen


@dataclass(frozen=True)
class DepthLaw:
    """The envelope the monitor applies: scale factor k and near-field law (knee 0: none)."""

    k: float
    knee_m: float
    exponent: float
    max_factor: float
    from_estimator: bool

    def describe(self) -> dict:
        return {"k": round(self.k, 4), "near_knee_m": self.knee_m, "near_exponent": self.exponent,
                "near_max_factor": self.max_factor, "from": "estimator" if self.from_estimator else "settings"}


def resolve_law(settings: CollisionMonitorSettings, envelope: DepthErrorEnvelope) -> DepthLaw:
    """Hand-set values win; the rest come from the estimator's declared envelope."""
    s = settings
    by_hand = (s.depth_near_factor, s.depth_near_knee_m, s.depth_near_exponent, s.depth_near_max_factor)
    knee = envelope.near_knee_m if envelope.has_near_law else 0.0
    return DepthLaw(
        k=float(s.depth_near_factor if s.depth_near_factor is not None else envelope.scale_factor(s.depth_sigmas)),
        knee_m=float(s.depth_near_knee_m if s.depth_near_knee_m is not None else knee),
        exponent=float(s.depth_near_exponent if s.depth_near_exponent is not None else envelope.near_exponent),
        max_factor=float(s.depth_near_max_factor if s.depth_near_max_factor is not None else envelope.near_max_factor),
        from_estimator=all(v is None for v in by_hand))


# -- the monitor ---------------------------------------------------------------------------------
@dataclass
class _Flown:
    start_s: float
    setpoint: Setpoint


@dataclass
class CollisionMonitor:
    """Checks setpoints against the newest depth frames and the map (see the module doc).

    The loop calls :meth:`add_frame` with every fused frame, :meth:`check` before every
    setpoint, :meth:`flown` after it; :meth:`report` gives the summary's section."""

    settings: CollisionMonitorSettings
    T_body_camera: np.ndarray
    max_duration_s: float = 5.0
    depth_envelope: DepthErrorEnvelope = UNDECLARED_ENVELOPE  # the estimator's declared error
    active: bool = True
    off_reason: str = ""
    frames: deque = field(default_factory=deque)  # of lists of FrameObstacles (one per view), newest last
    history: deque = field(default_factory=deque)  # of _Flown, oldest first
    measured_latency_s: float = 0.0
    counts: dict = field(default_factory=lambda: {"checked": 0, SLOWDOWN: 0, STOP: 0})
    by_source: dict = field(default_factory=dict)
    slowed_distance_m: float = 0.0
    min_free_m: Optional[float] = None
    log: list = field(default_factory=list)
    _spell: Optional[dict] = None

    LOG_LIMIT = 100  # spells kept in the summary's log (the counts go on)

    def __post_init__(self):
        self.law = resolve_law(self.settings, self.depth_envelope)

    # -- inputs ----------------------------------------------------------------------------------
    def add_frame(self, record, now_s: float) -> None:
        """A fused frame (``FrameRecord``): keep its views' readings in their own camera frames."""
        if not self.active:
            return
        frame = record.observation.frame
        s = self.settings
        T_world_body = frame.T_world_camera @ np.linalg.inv(self.T_body_camera)
        R = T_world_body[:3, :3]
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, si = math.cos(-yaw), math.sin(-yaw)
        T_level_body = np.eye(4)
        T_level_body[:3, :3] = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]]) @ R  # roll, pitch only
        views = []
        for view, depth in zip(record.views, record.depths):
            law = self.law
            block, rays, z_lo, z_hi, infl, seen = reduce_view(depth.depth_m, depth.camera, law.k,
                                                              s.max_range_m, s.block_angle_rad, law.knee_m,
                                                              law.exponent, law.max_factor,
                                                              s.depth_law_margin)
            T_level_view = T_level_body @ self.T_body_camera @ view.T_camera_view
            R, t = T_level_view[:3, :3], T_level_view[:3, 3]
            views.append(FrameObstacles(float(min(frame.timestamp_s, now_s)), float(T_world_body[2, 3]), T_level_view,
                                        depth.camera, block, (z_lo[:, None] * rays) @ R.T + t,
                                        (z_hi[:, None] * rays) @ R.T + t, infl, seen, frame.index,
                                        (float(T_world_body[0, 3]), float(T_world_body[1, 3]), float(yaw))))
        self.frames.append(views)
        while len(self.frames) > s.frames:
            self.frames.popleft()
        self.measured_latency_s = max(0.0, now_s - views[0].time_s) if views else self.measured_latency_s

    def flown(self, setpoint: Setpoint, start_s: float) -> None:
        """A setpoint was flown from ``start_s`` on the vehicle clock (it holds until the next)."""
        if not self.active:
            return
        self.history.append(_Flown(float(start_s), setpoint))
        horizon = max(self.settings.max_frame_age_s, self.settings.stopping_time_s) + 1.0
        while len(self.history) > 1 and self.history[1].start_s < start_s - horizon:
            self.history.popleft()

    # -- relative motion -------------------------------------------------------------------------
    def motion_since(self, t_frame_s: float, now_s: float) -> np.ndarray:
        """(x, y, yaw) of the body now in the level body frame at ``t_frame_s``, from the setpoints
        flown in between (each holds until the next one starts)."""
        pose = np.zeros(3)
        items = list(self.history)
        for i, item in enumerate(items):
            end = items[i + 1].start_s if i + 1 < len(items) else now_s
            a, b = max(item.start_s, t_frame_s), min(end, now_s)
            if b > a:
                sp = item.setpoint
                pose = _compose(pose, arc_poses(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, np.array([b - a]))[0])
        return pose

    # -- the check -------------------------------------------------------------------------------
    def reaction_s(self) -> float:
        s = self.settings
        if s.horizon_s is not None:
            return s.horizon_s
        latency = s.latency_s if s.latency_s is not None else self.measured_latency_s
        return latency + s.stopping_time_s

    def recent_speed_m_s(self, now_s: float) -> float:
        """The fastest the body may still be moving: the largest speed commanded over the last
        ``stopping_time_s`` (a lagging body is still on its way from the earlier commands)."""
        since = now_s - self.settings.stopping_time_s
        items = list(self.history)
        speed = 0.0
        for i, item in enumerate(items):
            end = items[i + 1].start_s if i + 1 < len(items) else now_s
            if end >= since:
                speed = max(speed, math.hypot(item.setpoint.vx_m_s, item.setpoint.vy_m_s))
        return speed

    def check(self, setpoint: Setpoint, state, now_s: float, map_clearance=None) -> MonitorDecision:
        """The decision for ``setpoint`` (already validated) flown from ``state`` (estimated: its
        height, its speed and, for the map and the odometry placement, its pose) at ``now_s``.
        ``map_clearance``: the map's ``clearance`` function (None: depth only)."""
        if not self.active:
            return MonitorDecision(setpoint)
        s = self.settings
        self.counts["checked"] += 1
        v = math.hypot(setpoint.vx_m_s, setpoint.vy_m_s)
        if v < _MOVING_M_S:
            self._end_spell()
            return MonitorDecision(setpoint)  # hover or yaw in place: the body does not move
        T = float(setpoint.duration_s)
        R = self.reaction_s()
        own_m = v * T  # the setpoint's own arc
        # The body may be faster than this command (it lags behind earlier, faster ones): what it
        # covers before it could stop is at least its present speed times the reaction time.
        v_now = max(float(np.hypot(*np.asarray(state.velocity_body_m_s, dtype=float)[:2])), self.recent_speed_m_s(now_s))
        stop_len = own_m + max(v, v_now) * R
        slow_len = stop_len + s.slowdown_distance_m
        h = s.sample_spacing_m
        lengths = np.arange(0.0, slow_len + h, h)
        poses = arc_poses(setpoint.vx_m_s / v, setpoint.vy_m_s / v, setpoint.yaw_rate_rad_s / v, lengths)
        # Height: from now toward the commanded height over the setpoint's own arc (the band of
        # heights checked spans both, whatever the height controller does in between).
        dz = (float(setpoint.height_m) - float(state.height_m)) * np.clip(lengths / max(own_m, 1e-9), 0.0, 1.0)
        body_pts = np.column_stack([poses[:, 0], poses[:, 1], dz])  # level body frame now, origin the body

        r_stop = s.body_radius_m + s.stop_margin_m + 0.5 * h
        r_slow = s.body_radius_m + s.slowdown_margin_m + 0.5 * h
        depth_d, seen = self._depth_distances(body_pts, state, now_s, r_slow)
        free_stop = {"depth": _free_length(depth_d, lengths, r_stop)}
        free_slow = {"depth": _free_length(depth_d, lengths, r_slow)}
        if s.use_map and map_clearance is not None:
            world = body_pts @ state.T_world_body[:3, :3].T + state.T_world_body[:3, 3]
            world[:, 2] = state.T_world_body[2, 3] + dz
            clearance = np.asarray(map_clearance(world), dtype=np.float64).reshape(-1)
            if clearance.shape != (len(world),):  # a map that answers the wrong number of values says nothing
                clearance = np.full(len(world), np.nan)
            free_stop["map"] = _free_length(clearance, lengths, r_stop)
            free_slow["map"] = _free_length(clearance, lengths, r_slow)

        def affordable(free_m: float) -> float:
            # The largest scale s whose own arc plus reaction distance fits in free_m: own_m +
            # max(s v, v_now) R <= free_m (the arc's length does not change with s).
            budget = free_m - own_m
            if budget < 0 or budget < v_now * R - 1e-12:
                return -1.0
            return budget / (v * R) if R > 0 else 1.0

        scales = {}
        for source, free in free_stop.items():
            if free is not None and free < stop_len:
                scales[source] = affordable(free)
        for source, free in free_slow.items():
            if free is not None and free < slow_len:
                scales[source] = min(scales.get(source, 1.0), s.slowdown_scale)
        seen_m = None
        if s.slow_unseen_turns and abs(setpoint.yaw_rate_rad_s) > _TURNING_RAD_S:
            unseen = np.nonzero(~seen[: np.searchsorted(lengths, stop_len, side="right")])[0]
            if len(unseen):
                seen_m = float(lengths[unseen[0] - 1]) if unseen[0] > 0 else 0.0
                if seen_m < own_m:
                    scales["unseen"] = -1.0  # its own arc leaves what was seen: nothing slow enough is checked
                else:
                    scales["unseen"] = max(s.min_scale, affordable(seen_m))
        if not scales or min(scales.values()) >= 1.0:
            self._end_spell()
            return MonitorDecision(setpoint)
        source = min(scales, key=scales.get)
        scale = min(1.0, scales[source])
        frees = [f for f in (*free_stop.values(), *free_slow.values(), seen_m) if f is not None]
        free_m = float(min(frees)) if frees else None
        smallest = max(s.min_scale, T / self.max_duration_s)
        if scale < smallest:
            why = (f"{source} conflict {free_m:.2f} m along the path" if free_m is not None else source)
            if source == "unseen":
                why = f"the turn leaves what the recent frames saw after {seen_m:.2f} m"
            decision = self.stop_decision(setpoint, source, free_m, f"{why}; speed {v:.2f} m/s")
        else:
            decision = MonitorDecision(
                replace(setpoint, vx_m_s=setpoint.vx_m_s * scale, vy_m_s=setpoint.vy_m_s * scale,
                        yaw_rate_rad_s=setpoint.yaw_rate_rad_s * scale, duration_s=T / scale),
                SLOWDOWN, float(scale), source, free_m, "collision monitor: slowdown zone")
        self._record(decision, now_s, own_m)
        return decision

    @staticmethod
    def stop_decision(setpoint: Setpoint, source: str, free_m: Optional[float], why: str) -> MonitorDecision:
        """A stop: hover where the body is (the setpoint's height), then the recoveries."""
        return MonitorDecision(replace(setpoint, vx_m_s=0.0, vy_m_s=0.0, yaw_rate_rad_s=0.0), STOP, 0.0, source,
                               free_m, f"collision monitor: stop zone ({why})")

    def refused(self, decision: MonitorDecision, why: str, now_s: float) -> MonitorDecision:
        """A slowed setpoint the vehicle's limits refuse becomes a stop (recorded as such)."""
        self.counts[SLOWDOWN] -= 1
        self.by_source[decision.source] -= 1
        stop = self.stop_decision(decision.setpoint, decision.source, decision.free_m, f"the slowed setpoint is refused: {why}")
        self._spell = None
        self._record(stop, now_s, 0.0)
        return stop

    def _placements(self, fo: "FrameObstacles", state, now_s: float) -> list:
        """Where the body is now in the level frame of ``fo``'s capture, as (x, y, yaw): from the
        setpoints flown since, and (``odometry_check``) from the odometry's relative motion."""
        out = [self.motion_since(fo.time_s, now_s)]
        if self.settings.odometry_check and fo.pose_xyyaw is not None:
            T = state.T_world_body
            x0, y0, yaw0 = fo.pose_xyyaw
            c, si = math.cos(yaw0), math.sin(yaw0)
            dx, dy = float(T[0, 3]) - x0, float(T[1, 3]) - y0
            odo = np.array([c * dx + si * dy, -si * dx + c * dy, _wrap(math.atan2(T[1, 0], T[0, 0]) - yaw0)])
            if abs(odo[0] - out[0][0]) + abs(odo[1] - out[0][1]) > 1e-3 or abs(_wrap(odo[2] - out[0][2])) > 1e-3:
                out.append(odo)
        return out

    def _depth_distances(self, body_pts: np.ndarray, state, now_s: float, reach_m: float):
        """(distance lower bound to the readings, seen by a camera or own space) per path sample;
        over several placements of the body, the smallest distance and seen only if seen in all."""
        s = self.settings
        height_m = float(state.height_m)
        dist = np.full(len(body_pts), np.inf)
        own = np.linalg.norm(body_pts, axis=1) <= s.body_radius_m  # the body's own space
        seen_all = None
        recent = [views for views in self.frames if views and now_s - views[0].time_s <= s.max_frame_age_s]
        placements = [self._placements(views[0], state, now_s) for views in recent]
        for k in range(max((len(p) for p in placements), default=1)):
            seen = own.copy()
            for views, places in zip(recent, placements):
                rel = places[min(k, len(places) - 1)]
                c, si = math.cos(rel[2]), math.sin(rel[2])
                pts = np.column_stack([rel[0] + c * body_pts[:, 0] - si * body_pts[:, 1],
                                       rel[1] + si * body_pts[:, 0] + c * body_pts[:, 1],
                                       body_pts[:, 2] + (height_m - views[0].height_m)])
                # Only segments whose bounds meet the path's box, widened by the largest zone and
                # the height band, can matter.
                widen = np.array([reach_m, reach_m, s.body_half_height_m])
                lo, hi = pts.min(axis=0) - widen, pts.max(axis=0) + widen
                for fo in views:
                    keep = fo.candidates(lo, hi)
                    if len(keep):
                        dist = np.minimum(dist, segment_distances(pts, fo.near[keep], fo.far[keep], fo.inflation[keep],
                                                                  s.body_half_height_m))
                    T = fo.T_view_level
                    seen |= _in_view(pts @ T[:3, :3].T + T[:3, 3], fo, s.max_range_m)
            seen_all = seen if seen_all is None else (seen_all & seen)
        return dist, seen_all

    # -- bookkeeping -----------------------------------------------------------------------------
    def _record(self, d: MonitorDecision, now_s: float, own_m: float) -> None:
        self.counts[d.zone] += 1
        self.by_source[d.source] = self.by_source.get(d.source, 0) + 1
        if d.zone == SLOWDOWN:
            self.slowed_distance_m += own_m
        if d.free_m is not None:
            self.min_free_m = d.free_m if self.min_free_m is None else min(self.min_free_m, d.free_m)
        spell = self._spell
        if spell is not None and spell["zone"] == d.zone == SLOWDOWN:
            spell["setpoints"] += 1
            spell["min_scale"] = min(spell["min_scale"], round(d.scale, 3))
            spell["distance_m"] = round(spell["distance_m"] + own_m, 4)
            if d.free_m is not None:
                spell["min_free_m"] = round(min(spell["min_free_m"] if spell["min_free_m"] is not None else d.free_m, d.free_m), 4)
            return
        self._end_spell()
        entry = {"time_s": round(now_s, 4), "zone": d.zone, "source": d.source, "setpoints": 1,
                 "min_scale": round(d.scale, 3), "distance_m": round(own_m if d.zone == SLOWDOWN else 0.0, 4),
                 "min_free_m": None if d.free_m is None else round(d.free_m, 4)}
        if len(self.log) < self.LOG_LIMIT:
            self.log.append(entry)
        self._spell = entry if d.zone == SLOWDOWN else None

    def _end_spell(self) -> None:
        self._spell = None

    def report(self) -> dict:
        """The summary's ``collision_monitor`` section."""
        s = self.settings
        if not self.active:
            return {"enabled": False, "why_off": self.off_reason}
        return {
            "enabled": True,
            "checked": self.counts["checked"],
            "interventions": self.counts[SLOWDOWN] + self.counts[STOP],
            "slowdowns": self.counts[SLOWDOWN],
            "stops": self.counts[STOP],
            "by_source": dict(self.by_source),
            "slowed_distance_m": round(self.slowed_distance_m, 4),
            "min_free_m": None if self.min_free_m is None else round(self.min_free_m, 4),
            "reaction_s": round(self.reaction_s(), 4),
            "depth_law": self.law.describe(),
            "depth_envelope_source": self.depth_envelope.source,
            "log": list(self.log),
        }



def describe_report(report: Optional[dict]) -> str:
    """The run line's sentence for a summary's ``collision_monitor`` section."""
    if not report:
        return "collision monitor: not recorded"
    if not report.get("enabled"):
        return f"collision monitor: off ({report.get('why_off', '')})"
    law = report.get("depth_law") or {}
    envelope = ""
    if law:
        near = f", near-field knee {law['near_knee_m']:g} m" if law.get("near_knee_m") else ""
        envelope = f"; depth envelope k {law['k']:.2f}{near} from the {law.get('from', 'settings')}"
    return (f"collision monitor: on ({report['stops']} stops, {report['slowdowns']} slowed setpoints "
            f"of {report['checked']} checked{envelope})")


def _free_length(distances: np.ndarray, lengths: np.ndarray, radius_m: float) -> Optional[float]:
    """Path length clear of ``radius_m`` before the first conflicting sample (None: all clear).
    The start is where the body already is: a path that starts nearer than ``radius_m`` may go
    on as long as it comes no nearer than it starts (the rule the loop holds recoveries to)."""
    if not len(distances):
        return None
    if np.isnan(distances[0]):
        return 0.0
    need = min(radius_m, float(distances[0]))
    bad = np.nonzero(~(distances[1:] >= need))[0]  # NaN (a source that cannot say) is a conflict
    if not len(bad):
        return None
    return float(lengths[bad[0]])  # sample bad[0] + 1 conflicts: clear up to the one before it


def _in_view(p: np.ndarray, fo: FrameObstacles, max_range_m: float) -> np.ndarray:
    """(M,) True where a path sample (view camera frame) projects onto a block with a valid
    reading in range, in front of the camera and within max_range_m."""
    cam = fo.camera
    z = p[:, 2]
    out = np.zeros(len(p), dtype=bool)
    front = (z > 1e-6) & (z <= max_range_m)
    if not np.any(front):
        return out
    u = cam.fx * p[front, 0] / z[front] + cam.cx
    v = cam.fy * p[front, 1] / z[front] + cam.cy
    inside = (u >= -0.5) & (u < cam.width - 0.5) & (v >= -0.5) & (v < cam.height - 0.5)
    bu = np.clip(np.floor((u + 0.5) / fo.block_px).astype(int), 0, fo.seen.shape[1] - 1)
    bv = np.clip(np.floor((v + 0.5) / fo.block_px).astype(int), 0, fo.seen.shape[0] - 1)
    out[np.nonzero(front)[0]] = inside & fo.seen[bv, bu]
    return out
