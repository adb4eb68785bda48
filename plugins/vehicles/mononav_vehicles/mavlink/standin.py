"""A MAVLink autopilot stand-in: a real MAVLink 2 peer on a socket, with simple dynamics.

It answers as an ArduCopter (GUIDED) or a PX4 multicopter (OFFBOARD) would, for the part of
the protocol MonoNav uses: HEARTBEAT with the autopilot's id and mode encoding, COMMAND_LONG
(SET_MESSAGE_INTERVAL, DO_SET_MODE, COMPONENT_ARM_DISARM, NAV_TAKEOFF, NAV_LAND) with
COMMAND_ACK, and SET_POSITION_TARGET_LOCAL_NED velocity commands in the body frames. It sends
telemetry only at the intervals it was asked for (a GCS that forgets to ask gets nothing but
HEARTBEAT): LOCAL_POSITION_NED, ATTITUDE, ODOMETRY, EKF_STATUS_REPORT, ESTIMATOR_STATUS,
SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE. Its estimate is its truth (no noise).

Dynamics: body velocity commands are turned into NED at the heading of the moment they arrive
and held (as ArduPilot and PX4 do), tracked with a first-order lag (``velocity_time_constant_s``,
0 = exactly); yaw rate likewise. Takeoff climbs at 1 m/s, landing descends at 0.5 m/s
(ArduCopter's LAND_SPEED default) and disarms on the ground. Failsafes modelled after the
autopilots' defaults: ArduPilot stops after 3 s without a velocity command in GUIDED
(GUID_TIMEOUT) and lands 5 s after the GCS heartbeat stops (FS_GCS_ENABLE set to land,
FS_GCS_TIMEOUT 5 s); PX4 leaves OFFBOARD for AUTO.LOITER 1 s after the setpoint stream stops
(COM_OF_LOSS_T).

Tests and drills drive faults from outside: :meth:`silence` (the autopilot's transmitter goes
quiet, its receiver still works), :meth:`mute_streams` (telemetry stops, HEARTBEAT goes on),
:meth:`pilot_mode` (the pilot flips the mode switch), :meth:`set_battery`,
:meth:`set_position_estimate`. Every message it received is kept, decoded,
in :attr:`received`.

Run it alone (then ``vehicle.connection: udpout:127.0.0.1:14560``)::

    python -m mononav_vehicles.mavlink.standin --flavour px4 --listen 127.0.0.1:14560

Only loopback addresses are accepted: it is a test peer, not a network service.
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..ticker import Ticker
from . import health
from .command import (AX_IGNORE, AY_IGNORE, AZ_IGNORE, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED,
                      MAV_FRAME_LOCAL_NED, VX_IGNORE, VY_IGNORE, VZ_IGNORE, YAW_RATE_IGNORE)
from .modes import (ARDUPILOT, AUTOPILOTS, GUIDED_MODE, LAND_MODE, MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4,
                    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED, PX4, custom_mode_of, mode_name)
from .wire import connect

# MAVLink ids (common.xml, ardupilotmega.xml).
MSG_SYS_STATUS, MSG_ATTITUDE, MSG_LOCAL_POSITION_NED = 1, 30, 32
MSG_BATTERY_STATUS, MSG_EKF_STATUS_REPORT, MSG_ESTIMATOR_STATUS = 147, 193, 230
MSG_EXTENDED_SYS_STATE, MSG_ODOMETRY = 245, 331
STREAMED = {"SYS_STATUS": MSG_SYS_STATUS, "ATTITUDE": MSG_ATTITUDE, "LOCAL_POSITION_NED": MSG_LOCAL_POSITION_NED,
            "BATTERY_STATUS": MSG_BATTERY_STATUS, "EKF_STATUS_REPORT": MSG_EKF_STATUS_REPORT,
            "ESTIMATOR_STATUS": MSG_ESTIMATOR_STATUS, "EXTENDED_SYS_STATE": MSG_EXTENDED_SYS_STATE,
            "ODOMETRY": MSG_ODOMETRY}
CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_DO_SET_MODE = 21, 22, 176
CMD_COMPONENT_ARM_DISARM, CMD_SET_MESSAGE_INTERVAL = 400, 511
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 0, 2, 3, 4
MAV_TYPE_QUADROTOR, MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 2, 3, 4
MAV_FRAME_BODY_FRD = 12
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2

TAKEOFF_SPEED_M_S = 1.0
LAND_SPEED_M_S = 0.5  # ArduCopter LAND_SPEED default (50 cm/s)
ARDUPILOT_GUIDED_TIMEOUT_S = 3.0  # GUID_TIMEOUT
ARDUPILOT_GCS_FAILSAFE_S = 5.0  # FS_GCS_TIMEOUT
PX4_OFFBOARD_LOSS_S = 1.0  # COM_OF_LOSS_T
PX4_OFFBOARD_STREAM_S = 0.5  # PX4 accepts OFFBOARD only with a setpoint this recent
LOOPBACK = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Received:
    """One decoded message the stand-in received: host monotonic time, type, fields."""

    time_s: float
    type: str
    fields: dict


@dataclass
class _Body:
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    yaw_rad: float = 0.0
    v_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rate_rad_s: float = 0.0


class AutopilotStandin:
    """``flavour``: 'ardupilot' or 'px4'. ``address``: a pymavlink connection string on loopback
    (default ``udpin:127.0.0.1:0``, an ephemeral port; :attr:`connection_for_vehicle` is the
    string a vehicle connects with). ``start_ned_m`` / ``start_heading_deg``: the pose on the
    ground in the autopilot's local NED frame."""

    def __init__(self, flavour: str = ARDUPILOT, address: str = "udpin:127.0.0.1:0",
                 start_ned_m=(0.0, 0.0, 0.0), start_heading_deg: float = 0.0,
                 velocity_time_constant_s: float = 0.0, battery_v: float = 16.4, battery_remaining_pct: int = 90,
                 tick_hz: float = 100.0, system_id: int = 1, position_estimate: bool = True,
                 heartbeat_hz: float = 1.0):
        if flavour not in AUTOPILOTS:
            raise ValueError(f"flavour {flavour!r}: expected one of {', '.join(AUTOPILOTS)}")
        host = address.split(":")[1] if address.count(":") >= 2 else ""
        if host not in LOOPBACK:
            raise ValueError(f"address {address!r}: the stand-in only listens on loopback (127.0.0.1)")
        self.flavour = flavour
        self.address = address
        self.system_id = int(system_id)
        self.velocity_time_constant_s = float(velocity_time_constant_s)
        self._period_s = 1.0 / float(tick_hz)
        self._heartbeat_period_s = 1.0 / float(heartbeat_hz)  # both autopilots: 1 Hz
        self._lock = threading.RLock()
        self._body = _Body(float(start_ned_m[0]), float(start_ned_m[1]), float(start_ned_m[2]),
                           math.radians(start_heading_deg))
        self._ground_down_m = float(start_ned_m[2])
        self._v_cmd_ned = np.zeros(3)
        self._yaw_rate_cmd = 0.0
        self._last_setpoint_s: Optional[float] = None
        self._last_gcs_heartbeat_s: Optional[float] = None
        self._takeoff_target_down_m: Optional[float] = None
        self.armed = False
        self.mode = "STABILIZE" if flavour == ARDUPILOT else "POSCTL"
        self.battery_v = float(battery_v)
        self.battery_remaining_pct = int(battery_remaining_pct)
        self.position_estimate = bool(position_estimate)
        self._silent = False
        self._muted: set[int] = set()  # message ids not sent (mute_streams)
        self._intervals_s: dict[int, float] = {}
        self._next_send_s: dict[int, float] = {}
        self._next_heartbeat_s = 0.0
        self.received: list[Received] = []
        self.events: list[tuple[float, str]] = []  # (time, what happened), for tests and the CLI
        self._t0 = time.monotonic()
        self._conn = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self.error: Optional[BaseException] = None

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> "AutopilotStandin":
        self._conn = connect(self.address, self.system_id, 1)
        self._thread = threading.Thread(target=self._run, name="MavlinkStandin", daemon=True)
        self._thread.start()
        return self

    @property
    def port(self) -> int:
        return int(self._conn.port.getsockname()[1])

    @property
    def connection_for_vehicle(self) -> str:
        """What a vehicle passes as ``vehicle.connection`` to reach this stand-in."""
        if self.address.startswith("udpin:"):
            return f"udpout:127.0.0.1:{self.port}"
        if self.address.startswith("udpout:"):
            return "udpin:" + self.address[len("udpout:"):]
        return self.address

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # -- faults and inspection (any thread) ----------------------------------------------------------
    def silence(self, silent: bool = True) -> None:
        """Stop (or resume) transmitting anything; commands are still received and obeyed."""
        with self._lock:
            self._silent = bool(silent)
            self._event(f"transmitter {'silent' if silent else 'back'}")

    def mute_streams(self, muted: bool = True, messages=None) -> None:
        """Stop (or resume) requested telemetry streams, all of them or the ``messages`` named
        (e.g. ``["EKF_STATUS_REPORT"]``), while HEARTBEAT and COMMAND_ACK still go out: what
        another ground station resetting the stream rates, or a link that only passes the
        heartbeat, looks like."""
        ids = set(STREAMED.values()) if messages is None else {STREAMED[name] for name in messages}
        with self._lock:
            self._muted = self._muted | ids if muted else self._muted - ids
            self._event(f"telemetry {'muted' if muted else 'back'}: {', '.join(messages or ['all streams'])}")

    def pilot_mode(self, name: str) -> None:
        """The pilot flips the transmitter's mode switch."""
        with self._lock:
            custom_mode_of(self.flavour, name)  # ValueError for a mode this autopilot does not have
            self._set_mode(name, "pilot")

    def set_battery(self, volts: float, remaining_pct: Optional[int] = None) -> None:
        with self._lock:
            self.battery_v = float(volts)
            if remaining_pct is not None:
                self.battery_remaining_pct = int(remaining_pct)

    def set_position_estimate(self, available: bool) -> None:
        with self._lock:
            self.position_estimate = bool(available)

    def time_s(self) -> float:
        return time.monotonic() - self._t0

    @property
    def height_m(self) -> float:
        with self._lock:
            return self._ground_down_m - self._body.down_m

    @property
    def position_ned_m(self) -> np.ndarray:
        with self._lock:
            b = self._body
            return np.array([b.north_m, b.east_m, b.down_m])

    @property
    def yaw_rad(self) -> float:
        with self._lock:
            return self._body.yaw_rad

    @property
    def on_ground(self) -> bool:
        return self.height_m <= 1e-3

    def messages(self, kind: str) -> list[Received]:
        with self._lock:
            return [r for r in self.received if r.type == kind]

    def commands(self, command_id: Optional[int] = None) -> list[Received]:
        return [r for r in self.messages("COMMAND_LONG") if command_id is None or r.fields["command"] == command_id]

    # -- the loop ----------------------------------------------------------------------------------
    def _run(self) -> None:
        ticker = Ticker(self._period_s)
        last = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                with self._lock:
                    self._receive(now)
                    self._step(now - last)
                    self._transmit(now)
                last = now
                ticker.wait(self._stop)
        except Exception as exc:  # kept for the test that drives it; the vehicle sees silence
            self.error = exc

    def _event(self, what: str) -> None:
        self.events.append((self.time_s(), what))

    def _receive(self, now: float) -> None:
        while True:
            msg = self._conn.recv_msg()
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            self.received.append(Received(now, kind, msg.to_dict()))
            if kind == "HEARTBEAT":
                self._last_gcs_heartbeat_s = now
            elif kind == "COMMAND_LONG" and msg.target_system in (0, self.system_id):
                result = self._command(msg, now)
                if not self._silent:
                    self._conn.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                    msg.get_srcComponent())
            elif kind == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system in (0, self.system_id):
                self._setpoint(msg, now)

    # -- commands -----------------------------------------------------------------------------------
    def _command(self, msg, now: float) -> int:
        c = msg.command
        if c == CMD_SET_MESSAGE_INTERVAL:
            message_id, interval_us = int(msg.param1), float(msg.param2)
            if interval_us < 0:
                self._intervals_s.pop(message_id, None)
            else:
                self._intervals_s[message_id] = max(interval_us, 1000.0) / 1e6 if interval_us > 0 else 0.1
                self._next_send_s[message_id] = now
            return MAV_RESULT_ACCEPTED
        if c == CMD_DO_SET_MODE:
            return self._set_mode_command(msg.param2, msg.param3, now)
        if c == CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                return self._arm(now)
            if not self.on_ground and msg.param2 != 21196:  # 21196: force (the autopilots' magic number)
                return MAV_RESULT_DENIED
            self._disarm("disarm command")
            return MAV_RESULT_ACCEPTED
        if c == CMD_NAV_TAKEOFF:
            if not self.armed or self.mode not in (GUIDED_MODE[self.flavour], "AUTO.TAKEOFF", "AUTO.LOITER"):
                return MAV_RESULT_DENIED
            altitude = float(msg.param7)
            if not (0.1 <= altitude <= 100.0):
                return MAV_RESULT_DENIED
            self._takeoff_target_down_m = self._ground_down_m - altitude
            self._event(f"takeoff to {altitude:.2f} m")
            return MAV_RESULT_ACCEPTED
        if c == CMD_NAV_LAND:
            self._set_mode(LAND_MODE[self.flavour], "NAV_LAND command")
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    def _set_mode_command(self, param2: float, param3: float, now: float) -> int:
        if self.flavour == ARDUPILOT:
            custom = int(param2)
        else:
            custom = (int(param2) << 16) | (int(param3) << 24)
        name = mode_name(self.flavour, custom)
        if "(" in name:
            return MAV_RESULT_UNSUPPORTED
        if name == GUIDED_MODE[self.flavour] and not self.position_estimate:
            return MAV_RESULT_FAILED  # both autopilots refuse guided/offboard without a position
        if self.flavour == PX4 and name == "OFFBOARD":
            if self._last_setpoint_s is None or now - self._last_setpoint_s > PX4_OFFBOARD_STREAM_S:
                return MAV_RESULT_DENIED  # PX4 wants the setpoint stream running first
        self._set_mode(name, "DO_SET_MODE command")
        return MAV_RESULT_ACCEPTED

    def _set_mode(self, name: str, why: str) -> None:
        if name != self.mode:
            self._event(f"mode {self.mode} -> {name} ({why})")
        self.mode = name
        self._takeoff_target_down_m = None if name != GUIDED_MODE[self.flavour] else self._takeoff_target_down_m
        self._v_cmd_ned = np.zeros(3)
        self._yaw_rate_cmd = 0.0

    def _arm(self, now: float) -> int:
        problem = health.estimate_problem(self._estimate_flags(), "EKF_STATUS_REPORT")
        if problem is not None or self.battery_v <= 0:
            return MAV_RESULT_FAILED
        if self.flavour == PX4 and self.mode not in ("OFFBOARD", "POSCTL", "AUTO.LOITER", "AUTO.TAKEOFF"):
            return MAV_RESULT_DENIED
        if self.flavour == ARDUPILOT and self.mode not in ("GUIDED", "LOITER", "POSHOLD", "ALT_HOLD", "STABILIZE"):
            return MAV_RESULT_DENIED
        self.armed = True
        self._event(f"armed in {self.mode}")
        return MAV_RESULT_ACCEPTED

    def _disarm(self, why: str) -> None:
        if self.armed:
            self._event(f"disarmed ({why})")
        self.armed = False
        self._v_cmd_ned = np.zeros(3)
        self._yaw_rate_cmd = 0.0
        self._takeoff_target_down_m = None

    def _setpoint(self, msg, now: float) -> None:
        self._last_setpoint_s = now
        if self.mode != GUIDED_MODE[self.flavour] or not self.armed:
            return
        if self.flavour == ARDUPILOT and self._takeoff_target_down_m is not None:
            return  # ArduCopter finishes its takeoff before it takes velocity targets
        velocity_used = not (msg.type_mask & (VX_IGNORE | VY_IGNORE | VZ_IGNORE))
        accel_ignored = (msg.type_mask & (AX_IGNORE | AY_IGNORE | AZ_IGNORE)) == (AX_IGNORE | AY_IGNORE | AZ_IGNORE)
        if not velocity_used or not accel_ignored:
            self._event(f"setpoint with type_mask {msg.type_mask} ignored (only velocity commands are modelled)")
            return
        v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        frame = msg.coordinate_frame
        if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            c, s = math.cos(self._body.yaw_rad), math.sin(self._body.yaw_rad)
            v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        elif frame != MAV_FRAME_LOCAL_NED:
            self._event(f"setpoint in frame {frame} ignored")
            return
        self._v_cmd_ned = v
        self._yaw_rate_cmd = 0.0 if msg.type_mask & YAW_RATE_IGNORE else float(msg.yaw_rate)

    # -- physics -------------------------------------------------------------------------------------
    def _estimate_flags(self) -> int:
        if self.position_estimate:
            return health.GOOD_FLAGS
        return health.ATTITUDE | health.VELOCITY_VERT | health.POS_VERT_ABS | health.CONST_POS_MODE

    def _step(self, dt: float) -> None:
        if dt <= 0:
            return
        now = time.monotonic()
        b = self._body
        target_v = np.zeros(3)
        target_w = 0.0
        if self.armed:
            if self.mode == LAND_MODE[self.flavour]:
                target_v = np.array([0.0, 0.0, LAND_SPEED_M_S])
            elif self.mode == GUIDED_MODE[self.flavour]:
                if self._takeoff_target_down_m is not None:
                    error = b.down_m - self._takeoff_target_down_m
                    target_v = np.array([0.0, 0.0, -min(TAKEOFF_SPEED_M_S, max(error, 0.0) / dt)])
                    if error <= 0.01:
                        self._takeoff_target_down_m = None
                        self._event("takeoff complete")
                else:
                    since = None if self._last_setpoint_s is None else now - self._last_setpoint_s
                    if self.flavour == PX4 and since is not None and since > PX4_OFFBOARD_LOSS_S:
                        self._set_mode("AUTO.LOITER", f"offboard setpoints lost for {since:.1f} s")
                    elif self.flavour == ARDUPILOT and since is not None and since > ARDUPILOT_GUIDED_TIMEOUT_S:
                        pass  # GUID_TIMEOUT: the vehicle stops and holds
                    else:
                        target_v, target_w = self._v_cmd_ned.copy(), self._yaw_rate_cmd
                gcs = self._last_gcs_heartbeat_s
                if (self.flavour == ARDUPILOT and gcs is not None and now - gcs > ARDUPILOT_GCS_FAILSAFE_S
                        and not self.on_ground):
                    self._set_mode("LAND", f"GCS failsafe: no GCS heartbeat for {now - gcs:.1f} s")
        tau = self.velocity_time_constant_s
        a = 1.0 if tau <= 0 else 1.0 - math.exp(-dt / tau)
        b.v_ned = b.v_ned + a * (target_v - b.v_ned)
        b.yaw_rate_rad_s = b.yaw_rate_rad_s + a * (target_w - b.yaw_rate_rad_s)
        b.north_m += b.v_ned[0] * dt
        b.east_m += b.v_ned[1] * dt
        b.down_m += b.v_ned[2] * dt
        b.yaw_rad = math.atan2(math.sin(b.yaw_rad + b.yaw_rate_rad_s * dt), math.cos(b.yaw_rad + b.yaw_rate_rad_s * dt))
        if b.down_m >= self._ground_down_m:  # the floor
            b.down_m = self._ground_down_m
            b.v_ned = np.array([b.v_ned[0], b.v_ned[1], min(b.v_ned[2], 0.0)])
            if self.armed and self.mode == LAND_MODE[self.flavour]:
                b.v_ned = np.zeros(3)
                b.yaw_rate_rad_s = 0.0
                self._disarm("landed")
        if not self.armed and self.on_ground:
            b.v_ned = np.zeros(3)
            b.yaw_rate_rad_s = 0.0

    # -- telemetry -------------------------------------------------------------------------------------
    def _time_boot_ms(self) -> int:
        return int(self.time_s() * 1000) & 0xFFFFFFFF

    def _transmit(self, now: float) -> None:
        if self._silent:
            return
        mav = self._conn.mav
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + self._heartbeat_period_s
            base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA if self.flavour == ARDUPILOT else MAV_AUTOPILOT_PX4
            mav.heartbeat_send(MAV_TYPE_QUADROTOR, autopilot, base, custom_mode_of(self.flavour, self.mode),
                               MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY)
        for message_id, interval in list(self._intervals_s.items()):
            if message_id in self._muted:
                continue
            if now >= self._next_send_s.get(message_id, 0.0):
                self._next_send_s[message_id] = now + interval
                self._send(message_id)

    def _send(self, message_id: int) -> None:
        mav = self._conn.mav
        b = self._body
        t_ms = self._time_boot_ms()
        if message_id == MSG_LOCAL_POSITION_NED and self.position_estimate:
            mav.local_position_ned_send(t_ms, b.north_m, b.east_m, b.down_m, *b.v_ned)
        elif message_id == MSG_ATTITUDE:
            mav.attitude_send(t_ms, 0.0, 0.0, b.yaw_rad, 0.0, 0.0, b.yaw_rate_rad_s)
        elif message_id == MSG_ODOMETRY and self.position_estimate:
            c, s = math.cos(b.yaw_rad), math.sin(b.yaw_rad)
            v_body = [c * b.v_ned[0] + s * b.v_ned[1], -s * b.v_ned[0] + c * b.v_ned[1], b.v_ned[2]]
            q = [math.cos(b.yaw_rad / 2), 0.0, 0.0, math.sin(b.yaw_rad / 2)]
            nan21 = [float("nan")] * 21
            mav.odometry_send(t_ms * 1000, MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD, b.north_m, b.east_m, b.down_m, q,
                              *v_body, 0.0, 0.0, b.yaw_rate_rad_s, nan21, nan21, 0, 0, 100)
        elif message_id == MSG_EKF_STATUS_REPORT and self.flavour == ARDUPILOT:
            mav.ekf_status_report_send(self._estimate_flags(), 0.01, 0.01, 0.01, 0.01, 0.0)
        elif message_id == MSG_ESTIMATOR_STATUS and self.flavour == PX4:
            mav.estimator_status_send(t_ms * 1000, self._estimate_flags(), 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.05, 0.05)
        elif message_id == MSG_SYS_STATUS:
            mav.sys_status_send(0, 0, 0, 200, int(self.battery_v * 1000), 500, self.battery_remaining_pct,
                                0, 0, 0, 0, 0, 0)
        elif message_id == MSG_BATTERY_STATUS:
            cells = [4100] * 4 + [65535] * 6
            mav.battery_status_send(0, 0, 0, 2500, cells, 500, -1, -1, self.battery_remaining_pct)
        elif message_id == MSG_EXTENDED_SYS_STATE:
            state = MAV_LANDED_STATE_ON_GROUND if self.on_ground else MAV_LANDED_STATE_IN_AIR
            mav.extended_sys_state_send(0, state)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mononav_vehicles.mavlink.standin",
                                     description="A MAVLink autopilot stand-in (ArduPilot or PX4 flavour) on loopback.")
    parser.add_argument("--flavour", choices=AUTOPILOTS, default=ARDUPILOT)
    parser.add_argument("--listen", default="127.0.0.1:14560", help="HOST:PORT to listen on (udpin); loopback only")
    parser.add_argument("--heading-deg", type=float, default=0.0, help="heading on the ground (from north)")
    parser.add_argument("--velocity-time-constant-s", type=float, default=0.0)
    args = parser.parse_args(argv)
    try:
        standin = AutopilotStandin(args.flavour, f"udpin:{args.listen}", start_heading_deg=args.heading_deg,
                                   velocity_time_constant_s=args.velocity_time_constant_s).start()
    except (ValueError, OSError) as exc:
        parser.exit(2, f"standin: {exc}\n")
    print(f"{args.flavour} stand-in listening on udpin:{args.listen}; fly it with "
          f"vehicle.connection: udpout:{args.listen}  (Ctrl-C ends)", flush=True)
    shown = 0
    try:
        while True:
            time.sleep(0.2)
            for t, what in standin.events[shown:]:
                print(f"{t:8.2f} s  {what}", flush=True)
            shown = len(standin.events)
    except KeyboardInterrupt:
        pass
    finally:
        standin.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
