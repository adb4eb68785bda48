"""The Crazyflie 2.1 vehicle: a real flight through cflib with a live FPV camera.

Threads: cflib's receive thread (log records -> state history), the camera thread (newest
frame), the setpoint thread (hover setpoints at ``setpoint_rate_hz``), the key thread (manual
override). The navigation loop's thread calls ``observe`` / ``apply``; ``apply`` only changes
what the setpoint thread sends and waits on the wall clock, so a slow depth estimate between
two ``apply`` calls never starves the Crazyflie of setpoints.

What is flown: the base command (takeoff ramp, planner setpoint, hover, landing ramp), unless a
manual primitive (w/a/d) is active, which overrides it for its duration. A planner setpoint is
held for its duration plus ``hold_last_setpoint_s`` (covering the pipeline's processing), then
the vehicle hovers until the next one. Before 'g' (or ``autonomy_at_start``) planner setpoints
are not flown: the vehicle hovers and manual keys work, as in the original.

cflib and OpenCV are imported only by ``start()`` (through link.py, commander.py and
camera_source.py), so selecting this plugin in a config stays cheap.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable, Optional

import numpy as np

from mononav_core.camera import CameraModel
from mononav_core.frames import camera_mount
from mononav_core.interfaces import Context, SetpointLimits, Vehicle
from mononav_core.types import Observation, Setpoint, StepEvents, VehicleState

from ..camera_config import camera_from_params
from ..live_vehicle import Lifecycle, NewFrames, frame_size_problem, land_then_close, sleep_until, start_or_close
from ..mounted_camera import MountedCamera
from .camera_source import refuse_missing_video_device  # no OpenCV import: that waits for start()
from .errors import CrazyflieError
from .hover_command import HoverCommand, hover_at, hover_command
from .keyboard import KeyReader, terminal_available
from .manual import KEY_BINDINGS, ManualPrimitive, manual_primitive
from .params import CrazyflieParams
from .safety import BatteryMonitor, Geofence, camera_timeout, staleness


class CrazyflieVehicle(MountedCamera, Vehicle[CrazyflieParams]):
    """A Crazyflie 2.1 with a Flow deck v2 and an analog FPV camera (see docs/crazyflie.md)."""

    Params = CrazyflieParams

    @classmethod
    def combination_test_params(cls):
        return "needs a Crazyflie on a radio link (its hardware-free tests use a fake CRTP driver: plugins/vehicles/tests/test_crazyflie_*.py)"

    def __init__(self, params: Optional[CrazyflieParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p: CrazyflieParams = self.params
        refuse_missing_video_device(p.resolved_camera_source(self.context.config_dir))
        self._t0 = time.monotonic()
        self._camera = self._load_camera(p)
        self._T_body_camera = camera_mount(math.radians(p.camera_pitch_down_deg), p.camera_offset_body_m)
        self._lock = threading.RLock()
        self._link = None
        self._frames = None
        self._keys: Optional[KeyReader] = None
        self._streamer = None
        self._yaw_sign = 1
        self._base: Callable[[float], Optional[HoverCommand]] = lambda now: None
        self._manual: Optional[ManualPrimitive] = None
        self._autonomy = p.autonomy_at_start
        self._emergency: Optional[str] = None
        self._stop_request: Optional[str] = None
        self._must_land: Optional[str] = None
        self._life = Lifecycle("CrazyflieVehicle")
        self._flight_start_s = 0.0
        self._new_frames = NewFrames()
        self._battery = BatteryMonitor(p.battery_min_v, p.battery_low_duration_s)
        self._geofence = Geofence(p.geofence_min_m, p.geofence_max_m)
        self.key_log: list[tuple[float, str, str]] = []  # (time, key, action) for the run log

    def _load_camera(self, p: CrazyflieParams) -> CameraModel:
        return camera_from_params(p.intrinsics_path, p.camera_name, p.capture_width, p.capture_height, self.context)

    # -- Vehicle interface: properties -----------------------------------------------------------
    @property
    def sends_setpoints(self) -> bool:
        return bool(self.params.fly)  # fly: false is the dry run: nothing commanded is flown

    @property
    def setpoint_limits(self) -> SetpointLimits:
        """The configured command limits (max_speed_m_s bounds |vx| and |vy| each, so it bounds the
        horizontal speed conservatively) and the geofence ceiling."""
        limits = self.params.command_limits()
        return SetpointLimits(max_speed_m_s=self.params.max_speed_m_s,
                              max_yaw_rate_rad_s=math.radians(self.params.max_yawrate_deg_s),
                              min_height_m=0.05, max_height_m=float(limits.max_height_m))

    def clock_s(self) -> float:
        return time.monotonic() - self._t0

    @property
    def streamer(self):
        """The setpoint thread (None with ``fly: false``); exposes ``sent`` for the run log."""
        return self._streamer

    # -- commands (called by the setpoint thread) -------------------------------------------
    def _to_command(self, sp: Setpoint) -> HoverCommand:
        p = self.params
        return hover_command(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, sp.height_m, p.yvel_gain, p.yawrate_gain,
                             self._yaw_sign, p.command_limits())

    def _command_at(self, now_s: float) -> Optional[HoverCommand]:
        with self._lock:
            if self._manual is not None:
                if self._manual.active(now_s):
                    return self._to_command(self._manual.setpoint_at(now_s))
                self._manual = None
            return self._base(now_s)

    def _commanded_height(self) -> float:
        streamer = self._streamer
        if streamer is not None and streamer.last_sent is not None:
            return streamer.last_sent.height_m
        return self.params.height_m

    def _set_hover(self, height_m: Optional[float] = None) -> None:
        z = self._commanded_height() if height_m is None else height_m
        with self._lock:
            self._base = lambda now: hover_at(z)

    def _set_ramp(self, z_from: float, z_to: float, duration_s: float) -> None:
        t0 = self.clock_s()

        def ramp(now: float) -> HoverCommand:
            w = min(max((now - t0) / duration_s, 0.0), 1.0)
            return hover_at(z_from + (z_to - z_from) * w)

        with self._lock:
            self._base = ramp

    def _set_setpoint(self, sp: Setpoint) -> None:
        command = self._to_command(sp)
        hold_until = self.clock_s() + sp.duration_s + self.params.hold_last_setpoint_s
        hover = hover_at(sp.height_m)
        with self._lock:
            self._base = lambda now: command if now < hold_until else hover

    # -- keys (called by the key thread) --------------------------------------------------------
    def _on_key(self, char: str) -> None:
        action = KEY_BINDINGS.get(char)
        if action is None:
            return
        now = self.clock_s()
        self.key_log.append((now, char, action))
        if action == "emergency":
            self._emergency_stop("emergency stop (q): motors stopped")
            return
        with self._lock:
            if action == "stop":
                self._stop_request = "manual stop (c): landing"
                self._manual = None
                z = self._commanded_height()
                self._base = lambda t: hover_at(z)
            elif action == "autonomy":
                self._autonomy = True
            elif self._life.flying and self._emergency is None and self._must_land is None:
                p = self.params
                self._manual = manual_primitive(
                    action, now, p.manual_speed_m_s, p.manual_yaw_rate_rad_s, p.manual_duration_s, p.height_m
                )

    def _emergency_stop(self, reason: str) -> None:
        with self._lock:
            self._emergency = reason
            self._manual = None
            self._base = lambda now: None
        if self._streamer is not None:
            self._streamer.stop_motors()

    # -- lifecycle --------------------------------------------------------------------------------
    def start(self) -> VehicleState:
        self._life.begin_start()
        return start_or_close(self._start, self.close)

    def _start_keyboard(self) -> None:
        p = self.params
        if p.keyboard == "off":
            have_terminal = False
        elif p.keyboard_device is not None:
            if not terminal_available(p.keyboard_device):
                raise CrazyflieError(f"vehicle.keyboard_device: {p.keyboard_device} is not a terminal I can read")
            have_terminal = True
        else:
            have_terminal = terminal_available()
        if have_terminal:
            self._keys = KeyReader(self._on_key, p.keyboard_device)
            self._keys.start()
        elif not p.autonomy_at_start:
            raise CrazyflieError(
                "no keyboard (stdin is not a terminal, or vehicle.keyboard is off) and vehicle.autonomy_at_start "
                "is false, so nothing could start autonomy or stop the flight by hand; run from a terminal, set "
                "vehicle.keyboard_device, or set vehicle.autonomy_at_start: true"
            )

    def _start(self) -> VehicleState:
        from .camera_source import FrameSource
        from .commander import SetpointStreamer, cflib_yawrate_sign
        from .link import CrazyflieLink

        p = self.params
        self._start_keyboard()

        source = p.resolved_camera_source(self.context.config_dir)
        self._frames = FrameSource(source, self.clock_s, p.capture_width, p.capture_height)
        self._frames.start()
        problem = frame_size_problem(self._frames.wait_first(p.camera_start_timeout_s).image, self._camera)
        if problem is not None:
            raise CrazyflieError(problem)

        self._yaw_sign = cflib_yawrate_sign()
        self._link = CrazyflieLink(self._link_uri(), self.clock_s, p.state_period_ms, p.health_period_ms,
                                   p.toc_cache_dir)
        self._link.connect(p.connect_timeout_s)
        self._link.start_logging()
        self._link.reset_estimator(p.estimator_settle_timeout_s, p.variance_threshold, p.variance_window)
        self._link.wait_for_state(max(1.0, 5 * p.state_period_ms / 1000.0))

        if p.fly:
            self._set_ramp(0.0, p.height_m, p.takeoff_duration_s)
            self._streamer = SetpointStreamer(self._link.commander, p.setpoint_rate_hz, self._command_at, self.clock_s)
            self._streamer.start()
            self._wait(p.takeoff_duration_s)
            self._set_hover(p.height_m)
            self._wait(p.takeoff_hold_s)
        self._life.flying = True
        self._flight_start_s = self.clock_s()
        return self._state()

    def _link_uri(self) -> str:
        return self.params.uri

    def _wait(self, duration_s: float) -> None:
        """Sleep on the wall clock, returning early on an emergency stop or a lost link."""
        sleep_until(self.clock_s, self.clock_s() + duration_s, self._interrupted)

    def _interrupted(self, now_s: float) -> Optional[str]:
        if self._emergency is not None:
            return self._emergency
        return (self._link.lost_reason or None) if self._link is not None else None

    # -- state and frames -------------------------------------------------------------------------
    def _state(self) -> VehicleState:
        sample = self._link.history.latest() if self._link is not None else None
        if sample is None:
            return VehicleState(self.clock_s(), np.eye(4), battery_v=None)
        return VehicleState(sample.time_s, sample.T_world_body, battery_v=self._link.battery_v)

    def observe(self) -> Observation:
        state = self._state()
        captured = self._frames.latest() if self._frames is not None else None
        frame = self._new_frames.frame(captured, lambda t: self._link.history.T_world_body_at(t), state,
                                       self._camera, self._T_body_camera)
        return Observation(state, frame)

    # -- safety -------------------------------------------------------------------------------------
    def _safety_reason(self, now_s: float) -> Optional[str]:
        p = self.params
        if self._emergency is not None:
            return self._emergency
        if self._must_land is not None:
            return self._must_land
        if self._stop_request is not None:
            return self._stop_request
        link = self._link
        if link.lost_reason is not None:
            if self._streamer is not None:
                self._streamer.stop()  # nothing reaches the vehicle any more: stop commanding
            return link.lost_reason
        if self._streamer is not None and self._streamer.error is not None:
            return f"setpoint stream failed: {self._streamer.error}"
        latest = link.history.latest()
        reason = staleness("state estimate", latest.time_s if latest else None, self._flight_start_s, now_s,
                           p.state_timeout_s)
        if reason:
            return reason
        reason = camera_timeout(self._frames, self._flight_start_s, now_s, p.camera_timeout_s)
        if reason:
            return reason
        reason = self._battery.update(link.battery_v, now_s)
        if reason:
            return reason
        if latest is not None:
            return self._geofence.check_body(latest.T_world_body, horizontal_only=not p.fly)
        return None

    def _check(self, now_s: float) -> Optional[str]:
        """The first safety reason, latched: the vehicle hovers (unless stopped) and must land."""
        reason = self._safety_reason(now_s)
        if reason is not None and self._must_land is None:
            self._must_land = reason
            with self._lock:
                self._manual = None
            if self._emergency is None and self._link.lost_reason is None:
                self._set_hover()
        return reason

    @property
    def autonomous(self) -> bool:
        """False until 'g' (or ``autonomy_at_start``): the loop then maps but does not plan."""
        return bool(self._autonomy)

    # -- flying ---------------------------------------------------------------------------------------
    def apply(self, setpoint: Setpoint) -> StepEvents:
        if not self._life.flying:
            raise RuntimeError("CrazyflieVehicle.apply() before start()")
        reason = self._check(self.clock_s())
        if reason is not None:
            return StepEvents(must_land=True, message=reason)
        start = self.clock_s()
        if self._autonomy:
            self._set_setpoint(setpoint)
            message = ""
        else:
            self._set_hover()
            message = "autonomy not started: hovering (press g)"
        reason = sleep_until(self.clock_s, start + setpoint.duration_s, self._check)
        if reason is not None:
            return StepEvents(must_land=True, message=reason)
        return StepEvents(message=message)

    def hover(self, duration_s: float = 0.5) -> None:
        if not self._life.flying or self._life.landed or self._emergency is not None:
            return
        if self._streamer is not None and self._link.lost_reason is None:
            self._set_hover()
        self._wait(duration_s)

    def land(self) -> None:
        if not self._life.begin_landing():
            return
        streamer = self._streamer
        if streamer is None or streamer.motors_stopped:
            return
        if self._link is None or self._link.lost_reason is not None or not streamer.running:
            streamer.stop()
            return
        with self._lock:
            self._manual = None
        self._set_ramp(self._commanded_height(), 0.0, self.params.land_duration_s)
        try:
            self._wait(self.params.land_duration_s)
        finally:  # also when a second Ctrl-C interrupts the descent: motors off, never left hovering
            streamer.stop_motors()

    def motors_off(self) -> None:
        """The ending's last resort, called only after ``land()`` failed or did not return: end
        the setpoint stream and send cflib's stop setpoint (motors off at once; the Crazyflie falls
        from where it is). Once sent, nothing more is streamed."""
        self._life.motors_cut()
        with self._lock:
            self._manual = None
            self._base = lambda now: None
        if self._streamer is not None:
            self._streamer.stop_motors()

    def close(self) -> None:
        if not self._life.begin_close():
            return
        problems = land_then_close(self.land if self._life.may_fly else None, self._streamer,
                                   (("keyboard", self._keys), ("camera", self._frames), ("radio link", self._link)))
        if problems:  # reached only when landing did not raise (its error goes first)
            raise CrazyflieError("closing the Crazyflie failed: " + "; ".join(problems))
