"""The MAVLink vehicle: an ArduPilot (GUIDED) or PX4 (OFFBOARD) multicopter through pymavlink.

Threads: the link's receive and heartbeat threads (link.py), the camera thread (camera.py), the
setpoint thread (velocity commands at ``setpoint_rate_hz``). The navigation loop's thread calls
``observe`` / ``apply``; ``apply`` only changes what the setpoint thread sends and waits on the
wall clock, so a slow depth estimate never starves the autopilot of setpoints.

What is flown: the base command (takeoff, planner setpoint, hover), a planner setpoint held for
its duration plus ``hold_last_setpoint_s``, then hover until the next one (as the Crazyflie).

Safety (docs/mavlink.md, "Failsafes"): a mode the vehicle did not ask for (the pilot's switch,
or an autopilot failsafe) is a manual override: the setpoint stream stops at once, nothing more
is commanded (no land, no mode change: the pilot has the aircraft) and the run ends recording
it. Heartbeat or telemetry loss, a bad estimate, low battery, the geofence, a camera timeout:
hover, then the autopilot's own landing mode.

pymavlink and OpenCV are imported only by ``start()``.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from mononav_core.camera import CameraModel
from mononav_core.frames import camera_mount
from mononav_core.interfaces import GROUND_TRUTH, Context, SetpointLimits, Vehicle
from mononav_core.types import GroundTruth, Observation, Setpoint, StepEvents, VehicleState

from ..camera_config import camera_from_params
from ..crazyflie.camera_source import refuse_missing_video_device  # no OpenCV import: that waits for start()
from ..crazyflie.safety import BatteryMonitor, Geofence, camera_timeout, staleness
from ..live_vehicle import Lifecycle, NewFrames, frame_size_problem, land_then_close, sleep_until, start_or_close
from ..mounted_camera import MountedCamera
from . import health
from .command import HOLD, VelocityCommand, VelocityLimits, setpoint_frame, velocity_command
from .errors import MavlinkError
from .frames import T_world_ned_at_takeoff, body_flu_velocity, ned_to_world_vector
from .modes import ARDUPILOT, GUIDED_MODE, LAND_MODE, PX4
from .params import MavlinkParams

_PX4_SETPOINTS_BEFORE_OFFBOARD = 6  # PX4 accepts OFFBOARD only with a setpoint stream (> 2 Hz) running
_CMD_ARM_DISARM = 400  # MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arm, 0 disarm
_FORCE_DISARM = 21196  # param2: disarm even in flight (ArduPilot's and PX4's documented value)


class MavlinkVehicle(MountedCamera, Vehicle[MavlinkParams]):
    """Any MAVLink multicopter running ArduPilot or PX4 (see docs/mavlink.md)."""

    Params = MavlinkParams
    # Ground truth only while a sim camera renders the images (the built vehicle says which).
    provides = frozenset({GROUND_TRUTH})

    @classmethod
    def combination_test_params(cls):
        """A short flight against the built-in stand-in (real MAVLink over 127.0.0.1) with the
        simulator's straight hallway rendered at the reported pose."""
        return {
            "standin": {"flavour": "ardupilot"},
            # 8 Hz at quarter-size ray casting (half the rays per second of the default 4 Hz at 0.5):
            # a fresh frame at nearly every observe of the short combination setpoints, so multi-view
            # depth has its first pair sooner, while the camera thread takes less CPU from the loop
            # on a loaded machine (the episode runs on the wall clock; tests/test_combinations.py).
            "sim_camera": {"world": {"family": "straight-hallway"},
                           "camera": {"frame_rate_hz": 8.0, "render_scale": 0.25}},
            "height_m": 0.4,
            "takeoff_hold_s": 0.2,
            "max_speed_m_s": 1.5,
            "max_yaw_rate_deg_s": 180.0,
        }

    def __init__(self, params: Optional[MavlinkParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p: MavlinkParams = self.params
        self._t0 = time.monotonic()
        self._T_body_camera = camera_mount(math.radians(p.camera_pitch_down_deg), p.camera_offset_body_m)
        self._sim_camera = None
        if p.sim_camera is not None:
            from .camera import SimRenderSource

            self._sim_camera = SimRenderSource(p.sim_camera, self.context.seed, self.clock_s, self._pose_for_camera,
                                               self._T_body_camera)
            self._camera = self._sim_camera.camera
        else:
            refuse_missing_video_device(p.resolved_camera_source(self.context.config_dir))
            self._camera = self._load_camera(p)
        self.provides = frozenset({GROUND_TRUTH}) if self._sim_camera is not None else frozenset()
        self._lock = threading.RLock()
        self._standin = None
        self._link = None
        self._frames = None
        self._stream = None
        self._frame_id: Optional[int] = None
        self._base: Callable[[float], Optional[VelocityCommand]] = lambda now: None
        self._height_target_m = 0.0
        self._expected_mode: Optional[str] = None  # watched while we command; None: not watching
        self._override: Optional[str] = None
        self._must_land: Optional[str] = None
        self._link_lost: Optional[str] = None
        self._life = Lifecycle("MavlinkVehicle")
        self._flight_start_s = 0.0
        self._new_frames = NewFrames()
        self._battery = BatteryMonitor(p.battery_min_v, p.battery_low_duration_s)
        self._geofence = Geofence(p.geofence_min_m, p.geofence_max_m)
        self._limits = VelocityLimits(p.max_speed_m_s, math.radians(p.max_yaw_rate_deg_s), p.max_vertical_speed_m_s,
                                      p.max_height_m())
        self.events: list[dict] = []  # what happened, for the run folder (mavlink_events.json)

    def _load_camera(self, p: MavlinkParams) -> CameraModel:
        return camera_from_params(p.intrinsics_path, p.camera_name, p.capture_width, p.capture_height, self.context)

    # -- Vehicle interface: properties -------------------------------------------------------------
    @property
    def default_goal_world_m(self) -> Optional[np.ndarray]:
        if self._sim_camera is None:
            return None
        return self._sim_camera.default_goal_world_m(self.params.height_m)

    @property
    def sends_setpoints(self) -> bool:
        return bool(self.params.fly)  # fly: false is the dry run: nothing commanded is flown

    @property
    def setpoint_limits(self) -> SetpointLimits:
        """The command limits (the loop refuses setpoints beyond them). In a dry run
        (``fly: false``) nothing is sent and the vehicle stands on the bench or is carried, so the
        planner's setpoints hold that height, the floor included: the height is not bounded below
        there (speed, yaw rate and the ceiling still are)."""
        p = self.params
        return SetpointLimits(max_speed_m_s=p.max_speed_m_s, max_yaw_rate_rad_s=math.radians(p.max_yaw_rate_deg_s),
                              min_height_m=0.05 if p.fly else -math.inf, max_height_m=p.max_height_m())

    def clock_s(self) -> float:
        return time.monotonic() - self._t0

    @property
    def autopilot(self) -> Optional[str]:
        return self._link.autopilot if self._link is not None else None

    @property
    def link(self):
        return self._link

    @property
    def stream(self):
        """The setpoint thread (None with ``fly: false``)."""
        return self._stream

    @property
    def standin(self):
        """The built-in autopilot stand-in when ``vehicle.standin`` is set."""
        return self._standin

    def _event(self, kind: str, message: str) -> None:
        self.events.append({"time_s": round(self.clock_s(), 3), "event": kind, "message": message})

    # -- commands (called by the setpoint thread) ----------------------------------------------------
    def _height_now(self) -> float:
        latest = self._link.history.latest() if self._link is not None else None
        return float(latest.T_world_body[2, 3]) if latest is not None else 0.0

    def _command_for(self, sp: Setpoint) -> VelocityCommand:
        return velocity_command(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, self._height_now(),
                                self.params.height_gain_per_s, self._limits)

    def _command_at(self, now_s: float) -> Optional[VelocityCommand]:
        with self._lock:
            if self._override is not None:
                return None
            return self._base(now_s)

    def _set_hover(self, height_m: Optional[float] = None) -> None:
        z = self._height_target_m if height_m is None else float(height_m)
        self._height_target_m = z
        with self._lock:
            self._base = lambda now: self._command_for(Setpoint(0.0, 0.0, 0.0, z, 0.0))

    def _set_setpoint(self, sp: Setpoint) -> None:
        hold_until = self.clock_s() + sp.duration_s + self.params.hold_last_setpoint_s
        self._height_target_m = float(sp.height_m)
        hover = Setpoint(0.0, 0.0, 0.0, sp.height_m, 0.0)
        self._command_for(sp)  # refuses a non-finite setpoint here, in the caller's thread

        def base(now: float) -> VelocityCommand:
            return self._command_for(sp if now < hold_until else hover)

        with self._lock:
            self._base = base

    # -- mode watch (receive thread) -------------------------------------------------------------------
    def _on_heartbeat(self, mode: str, armed: bool) -> None:
        expected = self._expected_mode
        if expected is None or self._override is not None:
            return
        if mode != expected or not armed:
            what = f"the autopilot left {expected} for {mode}" if mode != expected else "the autopilot disarmed"
            reason = (f"manual override: {what} (the pilot's switch or an autopilot failsafe); MonoNav stopped "
                      "commanding and leaves the aircraft to the pilot")
            with self._lock:  # the setpoint thread's provider reads _base under this lock
                self._base = lambda now: None  # from here nothing more is sent
                # Recorded before _override is published, so it precedes whatever the loop does about it.
                self._event("manual_override", f"{what}; setpoints stopped at t={self.clock_s():.3f} s")
                self._override = reason
            if self._stream is not None:
                self._stream.stop()  # returns once the thread has ended

    # -- lifecycle ------------------------------------------------------------------------------------------
    def start(self) -> VehicleState:
        self._life.begin_start()
        return start_or_close(self._start, self.close)

    def _start(self) -> VehicleState:
        from .link import MavlinkLink

        p = self.params
        device = p.connection
        if p.standin is not None:
            from .standin import AutopilotStandin

            s = p.standin
            self._standin = AutopilotStandin(s.flavour, start_ned_m=s.start_ned_m, start_heading_deg=s.start_heading_deg,
                                             velocity_time_constant_s=s.velocity_time_constant_s).start()
            device = self._standin.connection_for_vehicle
            self._event("standin", f"{s.flavour} stand-in on {device}")
        self._link = MavlinkLink(device, self.clock_s, p.source_system, p.source_component, p.baud, p.target_system)
        self._link.on_heartbeat = self._on_heartbeat
        self._link.start()
        self._link.wait_heartbeat(p.connect_timeout_s)
        link = self._link
        if p.autopilot != "auto" and link.autopilot != p.autopilot:
            raise MavlinkError(f"vehicle.autopilot is {p.autopilot} but the autopilot on {device} is {link.autopilot}")
        self._event("connected", f"{link.autopilot} system {link.target_system} component {link.target_component}, "
                                 f"mode {link.mode}, {'armed' if link.armed else 'disarmed'}")
        if link.armed:
            raise MavlinkError(f"the autopilot on {device} is already armed (mode {link.mode}); land and disarm it "
                               "before starting MonoNav")
        self._request_streams()
        self._wait_for_estimate()
        ground = link.latest_ned
        link.set_world(T_world_ned_at_takeoff(ground.T_ned_frd))
        self._event("world", "origin at the takeoff spot, x along the heading "
                             f"{math.degrees(math.atan2(ground.T_ned_frd[1, 0], ground.T_ned_frd[0, 0])):.1f} deg")
        link.wait_for(lambda: link.history.latest() is not None, max(1.0, 5.0 / p.state_rate_hz))
        reason = self._battery_reason(self.clock_s())
        if reason is not None:
            raise MavlinkError(f"refusing to take off: {reason}")

        if self._sim_camera is not None:
            self._frames = self._sim_camera
            self._frames.start()
        else:
            from .camera import CaptureSource

            self._frames = CaptureSource(p.resolved_camera_source(self.context.config_dir), self.clock_s,
                                         p.capture_width, p.capture_height, p.camera_latency_s)
            self._frames.start()
        problem = frame_size_problem(self._frames.wait_first(p.camera_start_timeout_s).image, self._camera)
        if problem is not None:
            raise MavlinkError(problem)

        if p.fly:
            self._take_off()
        self._life.flying = True
        self._flight_start_s = self.clock_s()
        return self._state()

    def _request_streams(self) -> None:
        p, link = self.params, self._link
        pose = ("LOCAL_POSITION_NED", "ATTITUDE") if link.autopilot == ARDUPILOT else ("ODOMETRY",)
        estimator = "EKF_STATUS_REPORT" if link.autopilot == ARDUPILOT else "ESTIMATOR_STATUS"
        for name in pose:
            link.request_interval(name, p.state_rate_hz, p.command_timeout_s, p.command_retries)
        for name in (estimator, "SYS_STATUS", "EXTENDED_SYS_STATE"):
            link.request_interval(name, p.health_rate_hz, p.command_timeout_s, p.command_retries)
        self._event("streams", f"{', '.join(pose)} at {p.state_rate_hz:g} Hz; {estimator}, SYS_STATUS, "
                               f"EXTENDED_SYS_STATE at {p.health_rate_hz:g} Hz")

    def _estimate_problem(self) -> Optional[str]:
        link = self._link
        if link.estimate_flags is None:
            return "no EKF_STATUS_REPORT / ESTIMATOR_STATUS received"
        return health.estimate_problem(link.estimate_flags, link.estimate_source)

    def _wait_for_estimate(self) -> None:
        p, link = self.params, self._link
        ok = link.wait_for(lambda: self._estimate_problem() is None and link.latest_ned is not None,
                           p.estimator_timeout_s)
        if not ok:
            problem = self._estimate_problem() or "no LOCAL_POSITION_NED / ODOMETRY received"
            raise MavlinkError(
                f"refusing to start without a position estimate after {p.estimator_timeout_s:g} s: {problem} "
                "(check the position source: optical flow, visual odometry or GPS, and EK3_SRC* / EKF2_AID_MASK)")

    def _take_off(self) -> None:
        p, link = self.params, self._link
        t, r = p.command_timeout_s, p.command_retries
        guided = GUIDED_MODE[link.autopilot]
        self._frame_id = setpoint_frame(link.autopilot)
        self._set_hover(0.0)
        if link.autopilot == PX4:
            # PX4: the setpoint stream must run before OFFBOARD is accepted; the climb is the height hold's.
            self._start_stream()
            stream = self._stream
            link.wait_for(lambda: stream.sent >= _PX4_SETPOINTS_BEFORE_OFFBOARD, 2.0)
            link.set_mode(guided, t, r)
            self._arm(guided)
            self._set_hover(p.height_m)
        else:
            link.set_mode(guided, t, r)
            self._arm(guided)
            link.require(22, (0, 0, 0, 0, 0, 0, p.height_m), f"takeoff to {p.height_m:g} m", t, r)
        reached = link.wait_for(lambda: self._height_now() >= p.height_m - max(0.05, 0.05 * p.height_m) or self._override is not None
                                or self._link_problem() is not None, p.takeoff_timeout_s)
        if self._override is not None:
            raise MavlinkError(f"takeoff interrupted: {self._override}")
        if not reached or self._link_problem() is not None:
            raise MavlinkError(f"takeoff: height {self._height_now():.2f} m after {p.takeoff_timeout_s:g} s "
                               f"(wanted {p.height_m:g} m){'; ' + self._link_problem() if self._link_problem() else ''}")
        self._set_hover(p.height_m)
        if self._stream is None:  # ArduPilot: velocity targets only once its takeoff is complete
            self._start_stream()
        self._event("takeoff", f"at {self._height_now():.2f} m")
        self._wait(p.takeoff_hold_s)

    def _arm(self, guided: str) -> None:
        """Arm, then watch the mode once HEARTBEAT confirms both (a heartbeat sent before the
        command must not read as an override)."""
        p, link = self.params, self._link
        link.require(_CMD_ARM_DISARM, (1,), "arming", p.command_timeout_s, p.command_retries)
        if not link.wait_for(lambda: link.armed and link.mode == guided, 3.0):
            raise MavlinkError(f"the autopilot acknowledged arming in {guided} but its HEARTBEAT says "
                               f"{'armed' if link.armed else 'disarmed'} in {link.mode}")
        self._expected_mode = guided
        self._event("armed", f"in {guided}")

    def _start_stream(self) -> None:
        from .link import SetpointStream

        self._stream = SetpointStream(self._link, self.params.setpoint_rate_hz, self._frame_id, self._command_at,
                                      self.clock_s)
        self._stream.start()

    def _wait(self, duration_s: float) -> None:
        """Sleep on the wall clock, returning early on a manual override or a lost link."""
        sleep_until(self.clock_s, self.clock_s() + duration_s, lambda now: self._override or self._link_problem())

    # -- state and frames -------------------------------------------------------------------------------
    def _pose_for_camera(self, time_s: float) -> Optional[np.ndarray]:
        link = self._link
        if link is None or link.history.latest() is None:
            return None
        return link.history.T_world_body_at(time_s)

    def _state(self) -> VehicleState:
        link = self._link
        sample = link.history.latest() if link is not None else None
        if sample is None:
            return VehicleState(self.clock_s(), np.eye(4), battery_v=None)
        v_world = ned_to_world_vector(link.T_world_ned, sample.v_ned_m_s)
        return VehicleState(sample.time_s, sample.T_world_body,
                            velocity_body_m_s=body_flu_velocity(sample.T_world_body, v_world),
                            battery_v=link.battery_v)

    def observe(self) -> Observation:
        state = self._state()
        rendered_T_world_body = None
        if self._frames is None:
            captured = None
        elif self._frames is self._sim_camera:
            captured, rendered_T_world_body = self._sim_camera.latest_with_pose()
        else:
            captured = self._frames.latest()
        frame = self._new_frames.frame(captured, lambda t: self._link.history.T_world_body_at(t), state,
                                       self._camera, self._T_body_camera)
        if frame is None:
            return Observation(state)
        ground_truth = None
        if rendered_T_world_body is not None:
            ground_truth = GroundTruth(rendered_T_world_body, rendered_T_world_body @ self._T_body_camera, None,
                                       self._sim_camera.render_depth)
        return Observation(state, frame, ground_truth=ground_truth)

    # -- safety ---------------------------------------------------------------------------------------------
    def _link_problem(self) -> Optional[str]:
        """Heartbeat or telemetry lost (latched): no HEARTBEAT for ``heartbeat_timeout_s``, no pose
        for ``state_timeout_s``, or no EKF_STATUS_REPORT / ESTIMATOR_STATUS for ``heartbeat_timeout_s``."""
        if self._link_lost is not None:
            return self._link_lost
        link, p, now = self._link, self.params, self.clock_s()
        if link is None or link.heartbeat_s is None:
            return None
        reason = staleness("autopilot HEARTBEAT", link.heartbeat_s, link.heartbeat_s, now, p.heartbeat_timeout_s)
        if reason is None and link.latest_ned is not None:
            reason = staleness("position telemetry", link.latest_ned.time_s, link.latest_ned.time_s, now,
                               p.state_timeout_s)
        if reason is None and link.estimate_s is not None:  # flying on an estimate whose health we no longer see
            reason = staleness(f"estimator status ({link.estimate_source})", link.estimate_s, link.estimate_s, now,
                               p.heartbeat_timeout_s)
        if reason is not None:
            self._link_lost = f"link lost: {reason}"
            self._event("link_lost", self._link_lost)
        return self._link_lost

    def _battery_reason(self, now_s: float) -> Optional[str]:
        link, p = self._link, self.params
        reason = self._battery.update(link.battery_v, now_s)
        if reason is None and p.battery_min_percent > 0 and link.battery_percent is not None \
                and link.battery_percent < p.battery_min_percent:
            reason = f"battery low: {link.battery_percent} % remaining, below {p.battery_min_percent} %"
        return reason

    def _safety_reason(self, now_s: float) -> Optional[str]:
        p = self.params
        if self._override is not None:
            return self._override
        if self._must_land is not None:
            return self._must_land
        reason = self._link_problem()
        if reason is not None:
            return reason
        if self._stream is not None and self._stream.error is not None:
            return f"setpoint stream failed: {self._stream.error}"
        problem = self._estimate_problem()
        if problem is not None:
            return f"estimate no longer good enough to fly on: {problem}"
        reason = camera_timeout(self._frames, self._flight_start_s, now_s, p.camera_timeout_s)
        if reason:
            return reason
        reason = self._battery_reason(now_s)
        if reason:
            return reason
        latest = self._link.history.latest()
        if latest is not None:
            return self._geofence.check_body(latest.T_world_body, horizontal_only=not p.fly)
        return None

    def _check(self, now_s: float) -> Optional[str]:
        """The first safety reason, latched: the vehicle hovers (unless overridden) and must land."""
        reason = self._safety_reason(now_s)
        if reason is not None and self._must_land is None:
            self._must_land = reason
            self._event("must_land", reason)
            if self._override is None:
                self._set_hover()
        return reason

    # -- flying -----------------------------------------------------------------------------------------------
    def apply(self, setpoint: Setpoint) -> StepEvents:
        if not self._life.flying:
            raise RuntimeError("MavlinkVehicle.apply() before start()")
        reason = self._check(self.clock_s())
        if reason is not None:
            return StepEvents(must_land=True, message=reason)
        if self.params.fly:
            self._set_setpoint(setpoint)
        else:
            velocity_command(setpoint.vx_m_s, setpoint.vy_m_s, setpoint.yaw_rate_rad_s, setpoint.height_m, 0.0)
        reason = sleep_until(self.clock_s, self.clock_s() + setpoint.duration_s, self._check)
        if reason is not None:
            return StepEvents(must_land=True, message=reason)
        return StepEvents()

    def hover(self, duration_s: float = 0.5) -> None:
        if not self._life.flying or self._life.landed or self._override is not None:
            return
        if self._stream is not None and self._link_problem() is None:
            self._set_hover()
        self._wait(duration_s)

    def land(self) -> None:
        if not self._life.begin_landing():
            return
        link, p = self._link, self.params
        if self._override is not None:
            self._event("land", "not commanded: manual override, the pilot has the aircraft")
            return
        if self._stream is None or link is None:
            return  # never took off (fly: false, or start failed before arming)
        self._expected_mode = None  # our own mode change follows
        land_mode = LAND_MODE[link.autopilot]
        lost = self._link_problem()
        # Over a lost link: a few quick tries (an ack may still come back), then the autopilot's own failsafe.
        tries, timeout = (3, min(0.3, p.command_timeout_s)) if lost else (p.command_retries, p.command_timeout_s)
        try:
            if link.autopilot == ARDUPILOT:
                link.set_mode(land_mode, timeout, tries)
            else:
                link.require(21, (0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan")), "landing",
                             timeout, tries)
        except MavlinkError as exc:
            if lost is None:
                raise
            self._event("land", f"land command sent over a lost link, not acknowledged ({exc}); the autopilot's "
                                "own failsafe (FS_GCS_ENABLE / NAV_DLL_ACT) must land it")
            self._stream.stop()
            return
        finally:
            self._stream.stop()  # the autopilot lands on its own from here
        self._event("land", f"{land_mode} commanded")
        if lost is not None:
            return
        landed = link.wait_for(lambda: not link.armed or self._link_problem() is not None, p.land_timeout_s)
        if landed and not link.armed:
            self._event("landed", "touched down and disarmed")
        else:
            self._event("land", f"not disarmed within {p.land_timeout_s:g} s"
                                + (f" ({self._link_problem()})" if self._link_problem() else ""))

    def motors_off(self) -> None:
        """The ending's last resort, called only after ``land()`` failed or did not return: force
        disarm (the motors stop at once and the aircraft falls from where it is). Not under a
        manual override: the pilot has the aircraft. Raises when the autopilot does not confirm."""
        link, p = self._link, self.params
        self._life.motors_cut()
        if self._override is not None:
            self._event("motors_off", "not commanded: manual override, the pilot has the aircraft")
            return
        if self._stream is None or link is None:
            return  # never armed (fly: false, or start failed before arming)
        self._stream.stop()
        self._expected_mode = None  # the disarm that follows is ours, not an override
        lost = self._link_problem()
        tries, timeout = (3, min(0.3, p.command_timeout_s)) if lost else (p.command_retries, p.command_timeout_s)
        link.require(_CMD_ARM_DISARM, (0, _FORCE_DISARM), "force disarm", timeout, tries)
        if not link.wait_for(lambda: not link.armed, p.command_timeout_s):
            raise MavlinkError("the autopilot acknowledged the force disarm but its HEARTBEAT still says armed")
        self._event("motors_off", "force disarm acknowledged: motors stopped")

    def close(self) -> None:
        if not self._life.begin_close():
            return
        try:
            problems = land_then_close(self.land if self._life.may_fly else None, self._stream,
                                       (("camera", self._frames), ("link", self._link), ("stand-in", self._standin)))
        finally:
            self._write_events()  # also when landing raised: the events say what happened
        if problems:  # reached only when landing did not raise (its error goes first)
            raise MavlinkError("closing the MAVLink vehicle failed: " + "; ".join(problems))

    def _write_events(self) -> None:
        out = self.context.output_dir
        if out is None or not self._life.started:
            return
        record = {"autopilot": self.autopilot, "events": self.events,
                  "status_texts": [] if self._link is None else [{"time_s": round(t, 3), "text": s}
                                                                 for t, s in self._link.status_texts],
                  "setpoints_sent": 0 if self._stream is None else self._stream.sent}
        try:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / "mavlink_events.json").write_text(json.dumps(record, indent=1))
        except OSError:
            pass  # the run's own files matter more; the events are also in the summary's reason
