"""The MAVLink link through pymavlink: heartbeats both ways, commands with acks, telemetry.

Threads: the receive thread (every message -> state, health, acks, mode), the heartbeat thread
(our GCS HEARTBEAT at 1 Hz, which the autopilots' GCS failsafes watch) and, while flying, the
setpoint thread (:class:`SetpointStream`). Sends from several threads go through one lock
(pymavlink's packer keeps a sequence number). Every message is stamped with the host's monotonic
vehicle clock on arrival.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..crazyflie.state_history import StateHistory
from ..live_vehicle import poll
from ..ticker import Ticker
from .command import VelocityCommand
from .errors import MavlinkError
from .frames import T_FRD_FLU, T_ned_frd_from_euler, T_ned_frd_from_quaternion
from .modes import MAV_MODE_FLAG_SAFETY_ARMED, autopilot_of, mode_name, mode_request
from .wire import connect

MSG = {"SYS_STATUS": 1, "ATTITUDE": 30, "LOCAL_POSITION_NED": 32, "BATTERY_STATUS": 147, "EKF_STATUS_REPORT": 193,
       "ESTIMATOR_STATUS": 230, "EXTENDED_SYS_STATE": 245, "ODOMETRY": 331}
CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_DO_SET_MODE = 21, 22, 176
CMD_COMPONENT_ARM_DISARM, CMD_SET_MESSAGE_INTERVAL = 400, 511
MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED", 5: "IN_PROGRESS",
              6: "CANCELLED"}
MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID = 6, 8
UINT16_MAX = 65535


@dataclass(frozen=True)
class PoseSample:
    """One pose report: host arrival time, body FRD -> local NED, NED velocity; ``T_world_body``
    (FLU, our world) once the world is fixed (StateHistory's sample shape)."""

    time_s: float
    T_ned_frd: np.ndarray
    v_ned_m_s: np.ndarray
    T_world_body: np.ndarray


class MavlinkLink:
    """One connection to one autopilot; ``close()`` is safe to call twice."""

    def __init__(self, device: str, clock: Callable[[], float], source_system: int = 255, source_component: int = 191,
                 baud: int = 115200, target_system: Optional[int] = None):
        self.device = device
        self._clock = clock
        self._conn = connect(device, source_system, source_component, baud)
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._ack = threading.Condition()
        self._acks: dict[int, tuple[int, float]] = {}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.target_system = target_system
        self.target_component = 1
        self.autopilot: Optional[str] = None
        self.heartbeat_s: Optional[float] = None
        self.armed = False
        self.custom_mode: Optional[int] = None
        self.mode: Optional[str] = None
        self.on_heartbeat: Optional[Callable[[str, bool], None]] = None  # (mode, armed), receive thread
        self.history = StateHistory(max_samples=1000)
        self.latest_ned: Optional[PoseSample] = None
        self._attitude: Optional[tuple[float, float, float]] = None
        self.T_world_ned = np.eye(4)
        self.estimate_flags: Optional[int] = None
        self.estimate_source: Optional[str] = None
        self.estimate_s: Optional[float] = None
        self.battery_v: Optional[float] = None
        self.battery_percent: Optional[int] = None
        self.landed_state: Optional[int] = None
        self.status_texts: list[tuple[float, str]] = []
        self.error: Optional[str] = None
        self.sent_heartbeats = 0

    # -- threads --------------------------------------------------------------------------------
    def start(self) -> None:
        for name, target in (("MavlinkReceive", self._receive_loop), ("MavlinkHeartbeat", self._heartbeat_loop)):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def _heartbeat_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.send(lambda mav: mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 0))
                self.sent_heartbeats += 1
            except Exception as exc:  # a closed socket at shutdown, or a serial port gone: the receive side reports
                self.error = f"sending HEARTBEAT failed: {type(exc).__name__}: {exc}"
            self._stop.wait(1.0)

    def _receive_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.05)
            except Exception as exc:  # the socket closed under us at shutdown, or a device error
                if self._stop.is_set():
                    return
                self.error = f"receiving failed: {type(exc).__name__}: {exc}"
                time.sleep(0.05)
                continue
            if msg is None:
                continue
            try:
                self._handle(msg)
            except Exception as exc:  # a malformed message must not end the link; keep the reason
                self.error = f"handling {msg.get_type()} failed: {type(exc).__name__}: {exc}"

    def send(self, fn) -> None:
        """Run ``fn(conn.mav)`` under the send lock (``fn`` calls one ``*_send``)."""
        with self._send_lock:
            fn(self._conn.mav)

    # -- receive ----------------------------------------------------------------------------------
    def _from_target(self, msg) -> bool:
        if self.target_system is None:
            return False
        return msg.get_srcSystem() == self.target_system and msg.get_srcComponent() == self.target_component

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        now = self._clock()
        if kind == "HEARTBEAT":
            if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
                return  # another ground station or a peripheral
            if self.target_system is None:
                self.target_system = msg.get_srcSystem()
            if msg.get_srcSystem() != self.target_system:
                return
            if self.autopilot is None:
                self.target_component = msg.get_srcComponent()
                self.autopilot = autopilot_of(msg.autopilot) or f"unknown autopilot {msg.autopilot}"
            if not self._from_target(msg):
                return
            with self._state_lock:
                self.heartbeat_s = now
                self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
                self.custom_mode = int(msg.custom_mode)
                self.mode = mode_name(self.autopilot, msg.custom_mode) if self.autopilot in ("ardupilot", "px4") else None
            if self.on_heartbeat is not None and self.mode is not None:
                self.on_heartbeat(self.mode, self.armed)
            return
        if not self._from_target(msg):
            return
        if kind == "COMMAND_ACK":
            with self._ack:
                self._acks[int(msg.command)] = (int(msg.result), now)
                self._ack.notify_all()
        elif kind == "ATTITUDE":
            self._attitude = (float(msg.roll), float(msg.pitch), float(msg.yaw))
        elif kind == "LOCAL_POSITION_NED":
            if self._attitude is not None:
                T = T_ned_frd_from_euler(msg.x, msg.y, msg.z, *self._attitude)
                self._add_pose(now, T, np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64))
        elif kind == "ODOMETRY":
            if msg.frame_id not in (1, 18, 20):  # MAV_FRAME_LOCAL_NED, LOCAL_FRD, ... only NED-like local frames
                return
            T = T_ned_frd_from_quaternion(msg.x, msg.y, msg.z, msg.q)
            v = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64)
            if msg.child_frame_id in (8, 12):  # body velocity (MAV_FRAME_BODY_NED legacy, MAV_FRAME_BODY_FRD)
                v = T[:3, :3] @ v
            self._add_pose(now, T, v)
        elif kind in ("EKF_STATUS_REPORT", "ESTIMATOR_STATUS"):
            with self._state_lock:
                self.estimate_flags, self.estimate_source, self.estimate_s = int(msg.flags), kind, now
        elif kind == "SYS_STATUS":
            with self._state_lock:
                if msg.voltage_battery not in (0, UINT16_MAX):
                    self.battery_v = msg.voltage_battery / 1000.0
                if msg.battery_remaining >= 0:
                    self.battery_percent = int(msg.battery_remaining)
        elif kind == "BATTERY_STATUS":
            with self._state_lock:
                if msg.battery_remaining >= 0:
                    self.battery_percent = int(msg.battery_remaining)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif kind == "STATUSTEXT":
            self.status_texts.append((now, str(msg.text)))

    def _add_pose(self, now: float, T_ned_frd: np.ndarray, v_ned: np.ndarray) -> None:
        if not (np.all(np.isfinite(T_ned_frd)) and np.all(np.isfinite(v_ned))):
            return  # an estimator reset or an invalid report: keep the last good one
        with self._state_lock:
            T_world_body = self.T_world_ned @ T_ned_frd @ T_FRD_FLU
            sample = PoseSample(now, T_ned_frd, v_ned, T_world_body)
            self.latest_ned = sample
            self.history.add(sample)

    def set_world(self, T_world_ned: np.ndarray) -> None:
        """Fix our world in the autopilot's NED frame; the history restarts in it."""
        with self._state_lock:
            self.T_world_ned = np.array(T_world_ned, dtype=np.float64)
            self.history = StateHistory(max_samples=1000)

    # -- connect and commands -------------------------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.heartbeat_s is not None and self.mode is not None:
                return
            if self.autopilot is not None and self.autopilot.startswith("unknown"):
                raise MavlinkError(f"vehicle.connection {self.device}: HEARTBEAT from system {self.target_system} "
                                   f"says {self.autopilot}; this vehicle flies ArduPilot or PX4")
            time.sleep(0.01)
        raise MavlinkError(
            f"no autopilot HEARTBEAT on {self.device} within {timeout_s:g} s (is the autopilot powered, the telemetry "
            "link or SITL running, and vehicle.connection right? udpin listens, udpout sends first)")

    def command(self, command: int, params=(0, 0, 0, 0, 0, 0, 0), timeout_s: float = 1.5, retries: int = 3,
                name: str = "") -> int:
        """COMMAND_LONG with retries (confirmation counts up) until a COMMAND_ACK; the MAV_RESULT."""
        p = list(params) + [0] * (7 - len(params))
        for confirmation in range(retries):
            sent_s = self._clock()
            self.send(lambda mav: mav.command_long_send(self.target_system, self.target_component, command,
                                                        confirmation, *p))
            deadline = time.monotonic() + timeout_s
            with self._ack:
                while time.monotonic() < deadline:
                    ack = self._acks.get(command)
                    if ack is not None and ack[1] >= sent_s and ack[0] != 5:  # 5: IN_PROGRESS, keep waiting
                        return ack[0]
                    self._ack.wait(min(0.02, max(0.0, deadline - time.monotonic())))
        raise MavlinkError(f"no COMMAND_ACK for {name or command} from the autopilot after {retries} tries "
                           f"of {timeout_s:g} s")

    def require(self, command: int, params, what: str, timeout_s: float, retries: int) -> None:
        result = self.command(command, params, timeout_s, retries, what)
        if result != 0:
            raise MavlinkError(f"the autopilot refused {what}: {MAV_RESULT.get(result, result)}")

    def request_interval(self, message: str, rate_hz: float, timeout_s: float, retries: int) -> None:
        interval_us = 1e6 / rate_hz
        self.require(CMD_SET_MESSAGE_INTERVAL, (MSG[message], interval_us), f"streaming {message} at {rate_hz:g} Hz",
                     timeout_s, retries)

    def set_mode(self, name: str, timeout_s: float, retries: int) -> None:
        r = mode_request(self.autopilot, name)
        self.require(CMD_DO_SET_MODE, (r.param1, r.param2, r.param3), f"mode {name}", timeout_s, retries)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        return poll(predicate, timeout_s)

    def send_setpoint(self, command: VelocityCommand, frame: int, time_boot_ms: int) -> None:
        fields = command.fields(time_boot_ms, self.target_system, self.target_component, frame)
        self.send(lambda mav: mav.set_position_target_local_ned_send(*fields))

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self._threads = []
        if self._conn is not None:
            try:
                self._conn.close()
            finally:
                self._conn = None


class SetpointStream:
    """Sends ``provider(now)`` (a VelocityCommand or None) at ``rate_hz`` whatever the loop does.

    ``stop()`` returns only once nothing more will be sent: the provider runs and the message
    leaves under the same lock that ``stop()`` takes."""

    def __init__(self, link: MavlinkLink, rate_hz: float, frame: int,
                 provider: Callable[[float], Optional[VelocityCommand]], clock: Callable[[], float]):
        self._link = link
        self._period_s = 1.0 / float(rate_hz)
        self._frame = frame
        self._provider = provider
        self._clock = clock
        self._gate = threading.Lock()
        self._stopped = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.sent = 0
        self.last_sent: Optional[VelocityCommand] = None
        self.last_sent_s: Optional[float] = None
        self.error: Optional[BaseException] = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="MavlinkSetpoints", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and not self._stopped.is_set()

    def _run(self) -> None:
        ticker = Ticker(self._period_s)
        while not self._stopped.is_set():
            try:
                with self._gate:
                    if self._stopped.is_set():
                        break
                    now = self._clock()
                    command = self._provider(now)
                    if command is not None:
                        self._link.send_setpoint(command, self._frame, int(now * 1000))
                        self.sent += 1
                        self.last_sent, self.last_sent_s = command, now
            except Exception as exc:  # kept; the vehicle reports it and lands
                self.error = exc
            ticker.wait(self._stopped)  # fell behind: never bursts to catch up

    def stop(self) -> None:
        with self._gate:
            self._stopped.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
