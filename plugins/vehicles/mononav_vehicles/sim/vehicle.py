"""The simulator vehicle: a Crazyflie-like quadrotor with a fish-eye camera in an indoor world.

Everything the navigation stack sees (``observe().state``, ``Frame.T_world_camera``) is the
drifting odometry estimate; the truth (``GroundTruth``, ``true_state()``,
``ground_truth_summary()``) is kept apart for the oracle and for evaluation.

Timing: the clock is simulated. Frames are captured every 1 / frame_rate_hz and delivered
``latency_s`` later with their capture-time pose; ``observe()`` returns the newest delivered
frame (older undelivered-to-the-caller frames are dropped, as a live video link does).
Frames are rendered when ``observe()`` hands them out, so dropped frames cost nothing; each
frame's look depends only on its capture pose and index, so this does not change any result.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict, deque
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from mononav_core.camera import CameraModel
from mononav_core.errors import ConfigError
from mononav_core.frames import camera_mount
from mononav_core.interfaces import GROUND_TRUTH, Context, SetpointLimits, Vehicle
from mononav_core.types import Frame, GroundTruth, Observation, Setpoint, StepEvents, VehicleState

from ..mounted_camera import MountedCamera
from .dynamics import BodyState, HoverDynamics
from .faults import FaultSchedule, jumped
from .odometry import FlowOdometry
from .params import MAX_WORLD_POSITION_M, SimParams

_GROUND_CLEARANCE_M = 0.02  # sphere centre above its radius when resting on the floor
_CONTACT_RESOLUTION_M = 1e-4
_JITTER_MIN_STEP_S = 1e-3  # a jittered frame stamp is at least this after the previous frame's


class SimConfigError(ConfigError, ValueError):
    """A world that cannot be built from valid params. A ConfigError for whoever builds the vehicle
    directly; also a ValueError so the run's assembly prefixes the config file and section."""


@dataclass(frozen=True)
class _Capture:
    index: int
    time_s: float
    T_world_body_true: np.ndarray
    T_world_body_est: np.ndarray
    timestamp_error_s: float = 0.0  # an injected frame_jitter fault


class SimVehicle(MountedCamera, Vehicle[SimParams]):
    """Plugin ``sim``: see docs/simulator.md."""

    Params = SimParams
    provides = frozenset({GROUND_TRUTH})

    def __init__(self, params: Optional[SimParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        from .appearance import Appearance, draw_appearance
        from .artifacts import AnalogArtifacts
        from .render import Renderer
        from .scene import WorldScene
        from .worlds import build_world

        p: SimParams = self.params
        self.seed = int(p.world.seed if p.world.seed is not None else self.context.seed)
        try:
            self.world = build_world(p.world, self.seed)
        except ValueError as exc:
            raise SimConfigError(f"world: {exc}") from None
        self.scene = WorldScene(self.world)
        self._camera = p.camera.camera()
        scale = p.camera.render_scale
        if scale < 1:
            w, h = max(8, round(self._camera.width * scale)), max(8, round(self._camera.height * scale))
            self._render_camera = self._camera.scaled(w, h)
        else:
            self._render_camera = self._camera
        self._T_body_camera = camera_mount(math.radians(p.camera.pitch_down_deg))
        look = p.world.appearance
        # A randomised world draws its look from its seed (default: the world seed); else the fixed look.
        self.appearance = (draw_appearance(look.seed if look.seed is not None else self.seed, p.world.family) if look.randomize
                           else Appearance())
        self.renderer = Renderer(self.scene, p.world.texture, self.seed, p.resolved_ground_truth_block_px(), self.appearance)
        self.artifacts = AnalogArtifacts(p.camera.artifacts, self.seed)
        self.dynamics = HoverDynamics(p.dynamics)
        self.radius_m = p.body_radius_m

        sx, sy = self.world.start_xy_m
        problem = self.scene.free_space_problem((sx, sy, p.takeoff_height_m), self.radius_m)
        if problem is not None:
            raise SimConfigError(f"world.start_xy_m: the start ({sx}, {sy}) at the takeoff height is not free: {problem}")
        if p.world.goal_m is not None:
            self._default_goal = np.array(p.world.goal_m, dtype=np.float64)
        elif self.world.default_goal_xy_m is not None:
            self._default_goal = np.array([*self.world.default_goal_xy_m, p.takeoff_height_m])
        else:
            self._default_goal = None

        self._true = BodyState(x_m=sx, y_m=sy, z_m=self.radius_m + _GROUND_CLEARANCE_M, yaw_rad=self.world.start_yaw_rad)
        self._odometry = FlowOdometry(p.odometry, self.context.rng("sim-odometry"), self._true)
        self._t = 0.0
        self._frame_period_s = 1.0 / p.camera.frame_rate_hz
        self._next_capture_s = 0.0
        self._capture_count = 0
        self._pending: deque[_Capture] = deque()
        self._height_command_m = self._true.z_m
        self._started = False
        self._landed = False
        self._closed = False
        self._crash: Optional[tuple[float, np.ndarray]] = None  # (time, contact point)
        self._min_clearance_m = math.inf
        self._true_distance_m = 0.0
        self.timing_s: dict[str, float] = defaultdict(float)
        self.frames_rendered = 0
        self.faults = FaultSchedule(p.faults, self.seed)
        self._duplicate: Optional[Observation] = None  # a frame to deliver once more (duplicate_frames)
        self._last_stamp_s = -math.inf  # the newest delivered frame's timestamp (frame_jitter keeps order)

    # -- properties ---------------------------------------------------------------------------
    @property
    def default_goal_world_m(self) -> Optional[np.ndarray]:
        return None if self._default_goal is None else self._default_goal.copy()

    @property
    def is_simulated(self) -> bool:
        return True

    @property
    def setpoint_limits(self) -> SetpointLimits:
        """The simulated airframe's command limits (the loop refuses setpoints beyond them)."""
        d = self.params.dynamics
        return SetpointLimits(max_speed_m_s=d.max_speed_m_s, max_yaw_rate_rad_s=math.radians(d.max_yaw_rate_deg_s),
                              min_height_m=d.min_height_m, max_height_m=d.max_height_m)

    @property
    def crashed(self) -> bool:
        return self._crash is not None

    def clock_s(self) -> float:
        return self._t

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> VehicleState:
        """Take off: climb to ``takeoff_height_m`` through the height dynamics."""
        self._check_open()
        if not self._started:
            self._started = True
            h = self.params.takeoff_height_m
            self._height_command_m = h
            for _ in range(100):  # at most 10 s of climbing
                self._advance((0.0, 0.0, 0.0, h), 0.1, navigating=False)
                if abs(self._true.z_m - h) < 0.01 or self.crashed:
                    break
        return self._estimated_state()

    def observe(self) -> Observation:
        self._check_open()
        if self._duplicate is not None:
            again, self._duplicate = self._duplicate, None
            return Observation(state=self._estimated_state(), frame=again.frame, ground_truth=again.ground_truth)
        latency = self.params.camera.latency_s
        newest = None
        while self._pending and self._pending[0].time_s + latency <= self._t + 1e-9:
            newest = self._pending.popleft()
        if newest is not None and self.faults.link_lost_since_s(self._t) is not None:
            newest = None  # in flight over a lost link: never arrives
        state = self._estimated_state()
        if newest is None:
            T_true = self._true.T_world_body()
            gt = GroundTruth(T_true, T_true @ self._T_body_camera, None, self.render_depth)
            return Observation(state=state, frame=None, ground_truth=gt)
        T_world_camera_true = newest.T_world_body_true @ self._T_body_camera
        t0 = time.perf_counter()
        image, depth = self.renderer.render_resized(self._camera, self._render_camera, T_world_camera_true)
        t1 = time.perf_counter()
        image = self.artifacts.apply(image, newest.index)
        self.timing_s["render"] += t1 - t0
        self.timing_s["artifacts"] += time.perf_counter() - t1
        self.frames_rendered += 1
        frame = Frame(
            image=image,
            camera=self._camera,
            timestamp_s=self._stamp(newest),
            T_world_camera=newest.T_world_body_est @ self._T_body_camera,
            index=newest.index,
        )
        gt = GroundTruth(newest.T_world_body_true, T_world_camera_true, depth, self.render_depth)
        observation = Observation(state=state, frame=frame, ground_truth=gt)
        if self.faults.duplicated(newest.time_s, newest.index):
            self._duplicate = observation
        return observation

    def _stamp(self, capture: _Capture) -> float:
        """The delivered frame's timestamp: the capture time plus an injected frame_jitter error,
        kept in delivery order. A host stamps frames as they arrive, in order, so a jittered stamp
        never goes back: one at or before the previous frame's is moved 1 ms after it (and none
        is before the clock's start). Without jitter the capture times already increase by a
        whole frame period (and a duplicated frame is the same Observation, not stamped again).
        The recording and every reader of it need increasing times."""
        stamp = max(capture.time_s + capture.timestamp_error_s, 0.0, self._last_stamp_s + _JITTER_MIN_STEP_S)
        self._last_stamp_s = stamp
        return stamp

    def apply(self, setpoint: Setpoint) -> StepEvents:
        self._check_open()
        if not self._started or self._landed:
            raise RuntimeError("SimVehicle.apply: call start() first (and not after land())")
        if self.crashed:
            self._advance(None, float(setpoint.duration_s), navigating=False)
            return self._crash_events("the vehicle has crashed earlier")
        lost = self.faults.link_lost_since_s(self._t)
        if lost is not None:  # the setpoint never arrives: the vehicle holds its height and stops
            command = (0.0, 0.0, 0.0, self._height_command_m)
        else:
            self._height_command_m = float(setpoint.height_m)
            command = self.dynamics.clamp(setpoint)
        hit = self._advance(command, float(setpoint.duration_s), navigating=True)
        if hit:
            return self._crash_events("collision")
        if lost is not None:
            since_s, land_after_s = lost
            if self._t - since_s >= land_after_s - 1e-9:
                return StepEvents(message=f"link to the vehicle lost since t={since_s:.2f} s (over {land_after_s:g} s): landing",
                                  must_land=True)
            return StepEvents(message=f"link lost since t={since_s:.2f} s: setpoint not received")
        if self.faults.battery_low(self._t):
            return StepEvents(message=f"battery low at t={self._t:.2f} s: landing", must_land=True)
        return StepEvents()

    def hover(self, duration_s: float = 0.5) -> None:
        self._check_open()
        if not self._started or self._landed:
            return
        command = None if self.crashed else (0.0, 0.0, 0.0, self._height_command_m)
        self._advance(command, float(duration_s), navigating=command is not None)

    def land(self) -> None:
        """Descend to the floor at the vertical speed limit, then stop (floor contact is no crash)."""
        self._check_open()
        if not self._started or self._landed:
            return
        if not self.crashed:
            rest = self.radius_m + _GROUND_CLEARANCE_M
            for _ in range(100):
                self._advance((0.0, 0.0, 0.0, rest), 0.1, navigating=False, collide=False)
                if abs(self._true.z_m - rest) < 0.01:
                    break
        self._true = HoverDynamics.stopped(self._true)
        self._landed = True

    def close(self) -> None:
        self._closed = True
        self._pending.clear()

    def render_frame(self, T_world_camera: np.ndarray, frame_index: int) -> np.ndarray:
        """The camera image (with this vehicle's artifacts) at a TRUE camera pose, as ``observe()``
        renders it; for data generation, which places the camera without flying."""
        image, _ = self.renderer.render_resized(self._camera, self._render_camera, T_world_camera)
        return self.artifacts.apply(image, frame_index)

    # -- ground truth -------------------------------------------------------------------------
    def render_depth(self, camera: CameraModel, T_world_camera: np.ndarray) -> np.ndarray:
        """Exact z-depth (HxW float32, NaN on no hit) of any camera at any TRUE pose."""
        t0 = time.perf_counter()
        depth = self.renderer.depth(camera, T_world_camera)
        self.timing_s["render_depth"] += time.perf_counter() - t0
        return depth

    def true_state(self) -> VehicleState:
        return self._state_of(self._true)

    def ground_truth_summary(self) -> dict:
        est = self._odometry.estimate.position_m
        return {
            "min_true_clearance_m": None if not math.isfinite(self._min_clearance_m) else float(self._min_clearance_m),
            "collision_point_world_m": None if self._crash is None else [float(v) for v in self._crash[1]],
            "collision_time_s": None if self._crash is None else float(self._crash[0]),
            "true_distance_m": float(self._true_distance_m),
            "final_odometry_error_m": float(np.linalg.norm(est - self._true.position_m)),
            "world": self.world.name,
            **({"faults": list(self.faults.log)} if self.faults.faults else {}),
        }

    def validate_goal(self, goal_world_m: np.ndarray) -> None:
        goal = np.asarray(goal_world_m, dtype=np.float64).reshape(-1)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal {goal.tolist()} must be three finite numbers [x, y, z] in metres")
        shown = "[" + ", ".join(f"{v:g}" for v in goal) + "]"
        if np.max(np.abs(goal)) > MAX_WORLD_POSITION_M:  # the scene's float32 queries would overflow
            raise ValueError(f"goal {shown} m cannot be reached in the {self.world.name} world: it is beyond "
                             f"+-{MAX_WORLD_POSITION_M:g} m, outside every simulated world")
        problem = self.scene.free_space_problem(goal, self.radius_m)
        if problem is not None:
            raise ValueError(f"goal {shown} m cannot be reached in the {self.world.name} world: {problem}")

    # -- internals ----------------------------------------------------------------------------
    def _check_open(self):
        if self._closed:
            raise RuntimeError("SimVehicle is closed")

    def _state_of(self, s: BodyState) -> VehicleState:
        return VehicleState(
            time_s=self._t,
            T_world_body=s.T_world_body(),
            velocity_body_m_s=np.array([s.vx_m_s, s.vy_m_s, s.vz_m_s]),
            yaw_rate_rad_s=float(s.yaw_rate_rad_s),
        )

    def _estimated_state(self) -> VehicleState:
        return self._state_of(self._odometry.estimate)

    def _crash_events(self, message: str) -> StepEvents:
        t, point = self._crash
        return StepEvents(collision=True, collision_point_world_m=point.copy(), message=f"{message} at t={t:.2f} s", must_land=True)

    def _advance(self, command, duration_s: float, navigating: bool, collide: bool = True) -> bool:
        """Fly ``command`` for ``duration_s`` in physics steps; True if the body hit the world.

        The true trajectory is integrated first (the dynamics are deterministic), then checked
        for contact in one batched distance query, cut at the first contact, and only then fed
        to the odometry and the camera schedule.
        """
        if duration_s <= 0:
            return False
        dt = self.params.physics_step_s
        n = int(math.floor(duration_s / dt + 1e-9))
        steps = [dt] * n
        rest = duration_s - n * dt
        if rest > 1e-9:
            steps.append(rest)
        t0 = time.perf_counter()
        states = [self._true]
        if command is None:  # crashed or landed: nothing moves
            states.extend([self._true] * len(steps))
        else:
            for h in steps:
                states.append(self.dynamics.step(states[-1], command, h))
        t1 = time.perf_counter()
        self.timing_s["physics"] += t1 - t0
        contact = None
        if collide and command is not None:
            positions = np.array([s.position_m for s in states])
            contact = self._first_contact(positions)
            if contact[0] is None:
                distances, contact = contact[1], None
            else:
                distances = contact[4]
            if navigating:
                self._min_clearance_m = min(self._min_clearance_m, float(np.min(distances)))
            self.timing_s["collision"] += time.perf_counter() - t1
        t2 = time.perf_counter()
        last = len(steps) if contact is None else contact[0]
        for i in range(last):
            self._true = states[i + 1]
            self._t += steps[i]
            if command is not None:
                self._odometry_step(steps[i])
            self._capture_due()
        if navigating and command is not None:
            flown = [s.position_m for s in states[: last + 1]]
            if contact is not None:
                flown.append(contact[2])
            flown = np.array(flown)
            self._true_distance_m += float(np.sum(np.linalg.norm(np.diff(flown, axis=0), axis=1)))
        if contact is not None:
            i, fraction, centre, point, _ = contact
            h = steps[i] * fraction
            if h > 0:
                self._odometry_step(h)
            self._t += h
            self._true = HoverDynamics.stopped(replace(self._true, x_m=centre[0], y_m=centre[1], z_m=centre[2]))
            self._crash = (self._t, point)
            self._capture_due()
        self.timing_s["odometry_and_schedule"] += time.perf_counter() - t2
        return contact is not None

    def _odometry_step(self, dt: float) -> None:
        """One odometry update, unless an injected fault freezes it; injected pose jumps land here."""
        if self.faults.odometry_frozen(self._t):
            self._odometry.estimate = HoverDynamics.stopped(self._odometry.estimate)
        else:
            self._odometry.step(self._true, dt)
        for jump in self.faults.pose_jumps(self._t):
            e = self._odometry.estimate
            x, y, z, yaw = jumped(e.x_m, e.y_m, e.z_m, e.yaw_rad, jump)
            self._odometry.estimate = replace(e, x_m=x, y_m=y, z_m=z, yaw_rad=yaw)

    def _capture_due(self):
        while self._next_capture_s <= self._t + 1e-9:
            index = self._capture_count
            if not self.faults.capture_lost(self._t, index):
                self._pending.append(_Capture(index, self._t, self._true.T_world_body(),
                                              self._odometry.estimate.T_world_body(),
                                              self.faults.timestamp_error_s(self._t, index)))
            self._capture_count += 1
            self._next_capture_s += self._frame_period_s
        while len(self._pending) > 256:  # nobody is observing: keep memory bounded
            self._pending.popleft()

    def _first_contact(self, positions: np.ndarray):
        """First contact of the sphere along the polyline ``positions`` (row 0: now).

        Returns (segment index, fraction along it, sphere centre at contact, contact point on
        the world, distances up to the contact), or (None, distances) without contact. Uses that the distance to the world is 1-Lipschitz: on a
        segment of length L between points at distances d0, d1 the distance stays above
        (d0 + d1 - L) / 2, so only segments where that bound dips below the radius are refined.
        """
        r = self.radius_m
        d = self.scene.distance(positions)
        lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
        suspicious = np.nonzero((d[:-1] + d[1:] - lengths) / 2 < r)[0]
        for i in suspicious:
            hit = self._refine(positions[i], positions[i + 1], d[i], d[i + 1], 0)
            if hit is not None:
                fraction = hit
                centre = positions[i] + fraction * (positions[i + 1] - positions[i])
                _, point = self.scene.closest(centre[None])
                return int(i), fraction, centre, point[0], np.concatenate([d[: i + 1], [r]])
        return None, d

    def _refine(self, a, b, da, db, depth) -> Optional[float]:
        """Fraction in [0, 1] of the first point on a->b closer than the radius, else None."""
        r = self.radius_m
        if da < r:
            return 0.0
        length = float(np.linalg.norm(b - a))
        if (da + db - length) / 2 >= r:
            return None
        if length <= _CONTACT_RESOLUTION_M or depth > 12:
            return 1.0 if db < r else None
        k = 8
        f = np.linspace(0.0, 1.0, k + 1)
        pts = a + f[:, None] * (b - a)
        dist = self.scene.distance(pts)
        for j in range(k):
            sub = self._refine(pts[j], pts[j + 1], dist[j], dist[j + 1], depth + 1)
            if sub is not None:
                return float(f[j] + sub * (f[j + 1] - f[j]))
        return None
