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
  view (never below ``min_scale``; the rest then relies on the map); one that could not stop
  within what was seen even at ``min_scale`` (its own arc and the reaction distance at that
  scale) is stopped. Straight and backward setpoints out of view rely on the map.

Actions: a **slowdown** scales the setpoint by s in (0, 1): (s vx, s vy, s yaw rate, height,
duration / s). Constant speed and yaw rate trace an arc fixed by its curvature (yaw rate /
speed) and its length (speed x duration); both are unchanged, so the scaled setpoint flies
exactly the arc that was checked (and that the planner checked), only slower, and the rest of
the plan still starts where the planner expects. A **stop** (no safe scale, or s below
``min_scale``) makes the loop hover; the first ``fresh_plans`` stops of a blocked spell ask the
planner afresh (``check_fresh_plans``: until the spell ends it hears which first setpoints
:meth:`would_stop`), a later one hands over to the recoveries (``StopCode.COLLISION_MONITOR``).

Modules: this one holds :class:`CollisionMonitor` (the inputs it keeps, the check and its
decision, the bookkeeping); :mod:`.monitor_settings` the settings, the decision record and the
run line; :mod:`.monitor_geometry` the swept-volume geometry (:func:`arc_poses`,
:func:`segment_distances`); :mod:`.monitor_depth` the depth views (:class:`FrameObstacles`,
:func:`nearest_surface_m`, the envelope applied). Everything public is importable from here.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Optional

import numpy as np
from numpy.typing import ArrayLike

from .depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope
from .monitor_depth import DepthLaw, FrameObstacles, in_view, nearest_surface_m, reduce_view, resolve_law
from .monitor_crawl import CrawlWatch
from .monitor_geometry import (arc_poses, closing_free_length, compose_se2, free_length, segment_distances, shorter_free,
                               wrap_angle)
from .monitor_settings import SLOWDOWN, STOP, CollisionMonitorSettings, MonitorDecision, describe_report
from .types import Setpoint, VehicleState

if TYPE_CHECKING:  # the pipeline imports the config, which imports this module's settings
    from .pipeline import FrameRecord

__all__ = ["CollisionMonitorSettings", "MonitorDecision", "CollisionMonitor", "arc_poses", "segment_distances",
           "nearest_surface_m", "FrameObstacles", "describe_report", "SLOWDOWN", "STOP", "DepthLaw", "resolve_law"]


# The map's ``clearance``: (N, 3) world points -> (N,) distances (m).
MapClearance = Callable[[np.ndarray], ArrayLike]

_MOVING_M_S = 1e-6  # slower than this a setpoint does not move the body: nothing to sweep
_TURNING_RAD_S = 1e-6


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
    frames: deque[list[FrameObstacles]] = field(default_factory=deque)  # one per frame (a view each), newest last
    history: deque[_Flown] = field(default_factory=deque)  # oldest first
    measured_latency_s: float = 0.0
    counts: dict[str, int] = field(default_factory=lambda: {"checked": 0, SLOWDOWN: 0, STOP: 0})
    by_source: dict[str, int] = field(default_factory=dict)
    slowed_distance_m: float = 0.0
    min_free_m: Optional[float] = None
    log: list[dict[str, Any]] = field(default_factory=list)
    _spell: Optional[dict[str, Any]] = None

    LOG_LIMIT = 100  # spells kept in the summary's log (the counts go on)

    def __post_init__(self) -> None:
        self.law = resolve_law(self.settings, self.depth_envelope)
        self.crawl = CrawlWatch(self.settings.crawl_s, self.settings.crawl_progress_m)

    # -- inputs ----------------------------------------------------------------------------------
    def add_frame(self, record: FrameRecord, now_s: float) -> None:
        """A fused frame (``FrameRecord``): keep its views' readings in their own camera frames."""
        if not self.active:
            return
        frame = record.observation.frame
        assert frame is not None  # a fused frame's record has its frame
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
                pose = compose_se2(pose, arc_poses(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, np.array([b - a]))[0])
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

    def check(self, setpoint: Setpoint, state: VehicleState, now_s: float,
              map_clearance: Optional[MapClearance] = None, goal_world_m: Optional[np.ndarray] = None,
              who: str = "planner") -> MonitorDecision:
        """The decision for ``setpoint`` (already validated) flown from ``state`` (estimated: its
        height, its speed and, for the map and the odometry placement, its pose) at ``now_s``.
        ``map_clearance``: the map's ``clearance`` function (None: depth only); ``goal_world_m``
        (None: no goal) and ``who`` commanded it ("planner" / "recovery") for the crawl watch."""
        if not self.active:
            return MonitorDecision(setpoint)
        self.counts["checked"] += 1
        decision, own_m = self._zones(setpoint, state, now_s, map_clearance)
        if who != "planner" or decision.zone == STOP:
            self.crawl.reset()  # a recovery, or a stop (the recoveries follow): the next crawl is watched afresh
        elif own_m > 0:
            crawl_s = self.crawl.update(now_s, state.position_m, goal_world_m, decision.zone == SLOWDOWN)
            if crawl_s is not None:
                self.crawl.reset()
                toward = "nearer the goal" if goal_world_m is not None else "from where the crawl began"
                decision = self.stop_decision(
                    setpoint, "crawl", decision.free_m,
                    f"slowed for {crawl_s:.1f} s without getting {self.settings.crawl_progress_m:g} m {toward}")
        if decision.zone is None:
            self._spell = None
        else:
            self._record(decision, now_s, own_m)
        return decision

    def would_stop(self, setpoint: Setpoint, state: VehicleState, now_s: float,
                   map_clearance: Optional[MapClearance] = None) -> bool:
        """Whether the zones would stop ``setpoint`` now (nothing recorded): a planner's question after a stop."""
        return self.active and self._zones(setpoint, state, now_s, map_clearance)[0].zone == STOP

    def _zones(self, setpoint: Setpoint, state: VehicleState, now_s: float,
               map_clearance: Optional[MapClearance]) -> tuple[MonitorDecision, float]:
        """(the zones' decision, the setpoint's own arc length) for a setpoint; nothing recorded."""
        s = self.settings
        v = math.hypot(setpoint.vx_m_s, setpoint.vy_m_s)
        if v < _MOVING_M_S:
            return MonitorDecision(setpoint), 0.0  # hover or yaw in place: the body does not move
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
        # The slowdown zone: the stop zone's footprint over the longer reach (what the body would
        # otherwise meet at speed) and, in its wider margin, only where the sweep closes on what it
        # meets (a wall beside a parallel path does not slow it).
        closing = s.slowdown_closing_rate
        free_stop = {"depth": free_length(depth_d, lengths, r_stop)}
        free_slow = {"depth": shorter_free(free_stop["depth"], closing_free_length(depth_d, lengths, r_slow, closing))}
        if s.use_map and map_clearance is not None:
            world = body_pts @ state.T_world_body[:3, :3].T + state.T_world_body[:3, 3]
            world[:, 2] = state.T_world_body[2, 3] + dz
            clearance = np.asarray(map_clearance(world), dtype=np.float64).reshape(-1)
            if clearance.shape != (len(world),):  # a map that answers the wrong number of values says nothing
                clearance = np.full(len(world), np.nan)
            free_stop["map"] = free_length(clearance, lengths, r_stop)
            free_slow["map"] = shorter_free(free_stop["map"], closing_free_length(clearance, lengths, r_slow, closing))

        def affordable(free_m: float) -> float:
            # The largest scale s whose own arc plus reaction distance fits in free_m: own_m +
            # max(s v, v_now) R <= free_m (the arc's length does not change with s).
            budget = free_m - own_m
            if budget < 0 or budget < v_now * R - 1e-12:
                return -1.0
            return budget / (v * R) if R > 0 else 1.0

        def slowed(free_m: float) -> float:  # approach: the share of the full-speed budget still free
            if s.slowdown_profile == "constant":
                return s.slowdown_scale
            return min(s.slowdown_scale, max(s.min_scale, (free_m - own_m) / (v * R + s.slowdown_distance_m)))

        scales = {}
        for source, free in free_stop.items():
            if free is not None and free < stop_len:
                scales[source] = affordable(free)
        for source, free in free_slow.items():
            if free is not None and free < slow_len:
                scales[source] = min(scales.get(source, 1.0), slowed(free))
        seen_m = None
        if s.slow_unseen_turns and abs(setpoint.yaw_rate_rad_s) > _TURNING_RAD_S:
            unseen = np.nonzero(~seen[: np.searchsorted(lengths, stop_len, side="right")])[0]
            if len(unseen):
                seen_m = float(lengths[unseen[0] - 1]) if unseen[0] > 0 else 0.0
                if seen_m < own_m + s.min_scale * v * R:
                    # Not even min_scale stops within what was seen (left to the map, such turns crept into a
                    # wall the drifted map misplaced: rrtstar, dead end seed 4, docs/results.md).
                    scales["unseen"] = -1.0
                else:
                    scales["unseen"] = max(s.min_scale, affordable(seen_m))
        if not scales or min(scales.values()) >= 1.0:
            return MonitorDecision(setpoint), own_m
        source = min(scales, key=lambda name: scales[name])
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
        return decision, own_m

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

    def _placements(self, fo: FrameObstacles, state: VehicleState, now_s: float) -> list[np.ndarray]:
        """Where the body is now in the level frame of ``fo``'s capture, as (x, y, yaw): from the
        setpoints flown since, and (``odometry_check``) from the odometry's relative motion."""
        out = [self.motion_since(fo.time_s, now_s)]
        if self.settings.odometry_check and fo.pose_xyyaw is not None:
            T = state.T_world_body
            x0, y0, yaw0 = fo.pose_xyyaw
            c, si = math.cos(yaw0), math.sin(yaw0)
            dx, dy = float(T[0, 3]) - x0, float(T[1, 3]) - y0
            odo = np.array([c * dx + si * dy, -si * dx + c * dy, wrap_angle(math.atan2(T[1, 0], T[0, 0]) - yaw0)])
            if abs(odo[0] - out[0][0]) + abs(odo[1] - out[0][1]) > 1e-3 or abs(wrap_angle(odo[2] - out[0][2])) > 1e-3:
                out.append(odo)
        return out

    def _depth_distances(self, body_pts: np.ndarray, state: VehicleState, now_s: float,
                         reach_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance lower bound to the readings, seen by a camera or own space) per path sample;
        over several placements of the body, the smallest distance and seen only if seen in all."""
        s = self.settings
        height_m = float(state.height_m)
        dist = np.full(len(body_pts), np.inf)
        own = np.linalg.norm(body_pts, axis=1) <= s.body_radius_m  # the body's own space
        seen_all = np.ones(len(body_pts), dtype=bool)  # seen in every placement so far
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
                    seen |= in_view(pts @ T[:3, :3].T + T[:3, 3], fo, s.max_range_m)
            seen_all &= seen
        return dist, seen_all

    # -- bookkeeping -----------------------------------------------------------------------------
    def _record(self, d: MonitorDecision, now_s: float, own_m: float) -> None:
        assert d.zone is not None  # only a slowdown or a stop is recorded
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
        self._spell = None
        entry = {"time_s": round(now_s, 4), "zone": d.zone, "source": d.source, "setpoints": 1,
                 "min_scale": round(d.scale, 3), "distance_m": round(own_m if d.zone == SLOWDOWN else 0.0, 4),
                 "min_free_m": None if d.free_m is None else round(d.free_m, 4)}
        if len(self.log) < self.LOG_LIMIT:
            self.log.append(entry)
        self._spell = entry if d.zone == SLOWDOWN else None

    def report(self) -> dict[str, Any]:
        """The summary's ``collision_monitor`` section."""
        if not self.active:
            return {"enabled": False, "why_off": self.off_reason}
        return {
            "enabled": True, "checked": self.counts["checked"],
            "interventions": self.counts[SLOWDOWN] + self.counts[STOP],
            "slowdowns": self.counts[SLOWDOWN], "stops": self.counts[STOP], "by_source": dict(self.by_source),
            "slowed_distance_m": round(self.slowed_distance_m, 4),
            "min_free_m": None if self.min_free_m is None else round(self.min_free_m, 4),
            "reaction_s": round(self.reaction_s(), 4),
            "depth_law": self.law.describe(),
            "depth_envelope_source": self.depth_envelope.source,
            "log": list(self.log),
        }
