"""A simulated Crazyflie behind a CRTP link driver, for tests without hardware.

``FakeCrtpDriver`` is registered in ``cflib.crtp.CLASSES`` and answers ``fake://<name>`` URIs.
Every packet cflib sends is turned into the bytes a radio would carry (header byte + payload)
and decoded from those bytes by ``FakeFirmware``, which implements the firmware side of the
protocols cflib uses on connection and in flight:

- link control: the sink request (protocol-version probe) and echo (latency pings);
- platform: protocol version;
- log: reset, TOC info / items (V2, protocol >= 4), block create / start / stop / delete, and
  periodic log-data packets for started blocks;
- param: TOC info / items, value reads and writes (V2);
- memory: the number of memories (none);
- commander: legacy RPYT setpoints, generic stop / hover (legacy type 5 with the firmware's
  yaw-rate negation, and type 10 without) and notify-stop.

Packet layouts follow cflib's own encoders (cflib/crazyflie/{toc,log,param,commander,
platformservice}.py) and the firmware decoders they talk to. The vehicle state is a simple
kinematic model driven by the received hover setpoints so that logged poses respond to
commands. Everything received is recorded with a host timestamp for the tests to inspect.
"""

from __future__ import annotations

import math
import queue
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Optional

from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPacket
from cflib.crtp.exceptions import WrongUriType

# CRTP ports (cflib.crtp.crtpstack.CRTPPort)
PORT_PARAM, PORT_COMMANDER, PORT_MEM, PORT_LOG = 0x02, 0x03, 0x04, 0x05
PORT_GENERIC, PORT_PLATFORM, PORT_LINKCTRL = 0x07, 0x0D, 0x0F

# Log TOC variable types (cflib LogTocElement.types) and param types (ParamTocElement.types).
LOG_FLOAT, LOG_UINT8 = 0x07, 0x01
LOG_FETCH = {0x01: ("<B", 1), 0x02: ("<H", 2), 0x03: ("<L", 4), 0x04: ("<b", 1), 0x05: ("<h", 2),
             0x06: ("<i", 4), 0x07: ("<f", 4), 0x08: ("<e", 2)}
PARAM_UINT8, PARAM_FLOAT = 0x08, 0x06
PARAM_PACK = {PARAM_UINT8: "<B", PARAM_FLOAT: "<f"}

LOG_VARIABLES = [
    ("stateEstimate", "x"), ("stateEstimate", "y"), ("stateEstimate", "z"),
    ("stateEstimate", "roll"), ("stateEstimate", "pitch"), ("stateEstimate", "yaw"),
    ("stateEstimate", "vx"), ("stateEstimate", "vy"), ("stateEstimate", "vz"),
    ("pm", "vbat"), ("kalman", "varPX"), ("kalman", "varPY"), ("kalman", "varPZ"),
]
PARAMS = [("kalman", "resetEstimation", PARAM_UINT8, 0), ("commander", "enHighLevel", PARAM_UINT8, 0)]

_FIRMWARES: dict[str, "FakeFirmware"] = {}


def register(firmware: "FakeFirmware") -> str:
    """Make ``firmware`` reachable at its URI through cflib; returns the URI."""
    import cflib.crtp

    if FakeCrtpDriver not in cflib.crtp.CLASSES:
        cflib.crtp.CLASSES.insert(0, FakeCrtpDriver)
    _FIRMWARES[firmware.uri] = firmware
    return firmware.uri


def unregister(firmware: "FakeFirmware") -> None:
    _FIRMWARES.pop(firmware.uri, None)
    firmware.stop()


@dataclass
class Received:
    """One decoded packet: host time, kind and values."""

    time_s: float
    kind: str  # 'hover', 'stop', 'rpyt', 'notify_stop', 'param_write', 'log_create', ...
    values: tuple = ()


@dataclass
class _LogBlock:
    block_id: int
    variables: list  # (toc index, fetch type)
    period_s: float = 0.1
    started: bool = False
    next_send_s: float = 0.0


@dataclass
class SimState:
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    pitch_deg: float = 0.0  # true (right-handed) pitch; logged with the firmware's inverted sign
    vx_body: float = 0.0
    vy_body: float = 0.0
    yaw_rate_deg_s: float = 0.0
    z_target: float = 0.0
    motors_on: bool = False


class FakeFirmware:
    """The Crazyflie side of the link, with a kinematic flight model.

    ``protocol_version``: what the platform service reports (>= 9 makes cflib send hover
    setpoints as type 10, <= 8 as legacy type 5 with negated yaw rate).
    ``variance_settles``: False keeps the Kalman position variance noisy forever.
    """

    def __init__(self, name: str = "cf", protocol_version: int = 10, vbat_v: float = 4.0,
                 variance_settles: bool = True, tick_s: float = 0.005):
        self.uri = f"fake://{name}"
        self.protocol_version = protocol_version
        self.vbat_v = vbat_v
        self.variance_settles = variance_settles
        self.tick_s = tick_s
        self.state = SimState()
        self.received: list[Received] = []
        self.raw_sent_to_host = 0
        self.paused_logging = False  # simulate radio silence on log data
        self._lock = threading.RLock()
        self._rx: "queue.Queue[Optional[bytes]]" = queue.Queue()
        self._blocks: dict[int, _LogBlock] = {}
        self._params = {f"{g}.{n}": [t, v] for g, n, t, v in PARAMS}
        self._reset_time_s = time.monotonic()
        self._last_setpoint_s: Optional[float] = None
        self._boot_s = time.monotonic()
        self._link_error_cb = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    # -- link side -------------------------------------------------------------------------
    def attach(self, link_error_cb) -> None:
        self._link_error_cb = link_error_cb
        self._rx = queue.Queue()
        self._stop.clear()
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._run, name="FakeFirmware", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._rx.put(None)
        if self._thread is not None:
            self._thread.join(timeout=2)

    def drop_link(self, message: str = "Too many packets lost!") -> None:
        """Report a link error through cflib's callback, as the radio driver does."""
        self._stop.set()
        cb = self._link_error_cb
        if cb is not None:
            cb(message)

    def _reply(self, port: int, channel: int, payload: bytes) -> None:
        header = ((port & 0x0F) << 4) | (3 << 2) | (channel & 0x03)
        self._rx.put(bytes([header]) + bytes(payload))

    def receive_raw(self, wait: float) -> Optional[bytes]:
        try:
            if wait < 0:
                return self._rx.get()
            if wait == 0:
                return self._rx.get_nowait()
            return self._rx.get(timeout=wait)
        except queue.Empty:
            return None

    # -- decoding ----------------------------------------------------------------------------
    def handle_raw(self, raw: bytes) -> None:
        """Decode one packet from its bytes on the wire."""
        port, channel, data = raw[0] >> 4, raw[0] & 0x03, raw[1:]
        now = time.monotonic()
        with self._lock:
            if port == PORT_LINKCTRL:
                self._linkctrl(channel, data)
            elif port == PORT_PLATFORM:
                if channel == 1 and data[:1] == b"\x00":
                    self._reply(PORT_PLATFORM, 1, bytes([0, self.protocol_version]))
            elif port == PORT_LOG:
                self._log(channel, data, now)
            elif port == PORT_PARAM:
                self._param(channel, data, now)
            elif port == PORT_MEM:
                if channel == 0 and data[:1] == b"\x01":  # CMD_INFO_NBR
                    self._reply(PORT_MEM, 0, bytes([1, 0]))
            elif port == PORT_COMMANDER:
                roll, pitch, yawrate, thrust = struct.unpack("<fffH", data[:14])
                self.received.append(Received(now, "rpyt", (roll, pitch, yawrate, thrust)))
                if thrust == 0:
                    self._motors_off()
            elif port == PORT_GENERIC:
                self._generic(channel, data, now)

    def _linkctrl(self, channel: int, data: bytes) -> None:
        if channel == 1:  # sink: answer with the magic string so cflib asks for the protocol version
            self._reply(PORT_LINKCTRL, 1, b"Bitcraze Crazyflie")
        elif channel == 0:  # echo
            self._reply(PORT_LINKCTRL, 0, data)

    def _toc(self, port: int, data: bytes, items: list[bytes]) -> None:
        cmd = data[0]
        if cmd == 3:  # CMD_TOC_INFO_V2: <H count> <I crc>, crc unique per content so no cache hit
            crc = (hash(tuple(items)) & 0xFFFFFFFF) or 1
            self._reply(port, 0, bytes([3]) + struct.pack("<HI", len(items), crc) + bytes([16, 16]))
        elif cmd == 2:  # CMD_TOC_ITEM_V2
            index = data[1] | (data[2] << 8)
            if index < len(items):
                self._reply(port, 0, bytes([2]) + struct.pack("<H", index) + items[index])
        elif cmd in (0, 1):
            raise AssertionError("the fake firmware only speaks TOC protocol V2 (protocol version >= 4)")

    def _log_items(self) -> list[bytes]:
        return [bytes([LOG_FLOAT]) + g.encode() + b"\0" + n.encode() + b"\0" for g, n in LOG_VARIABLES]

    def _log(self, channel: int, data: bytes, now: float) -> None:
        if channel == 0:
            self._toc(PORT_LOG, data, self._log_items())
            return
        if channel != 1:
            return
        cmd = data[0]
        if cmd == 5:  # reset
            self._blocks.clear()
            self.received.append(Received(now, "log_reset"))
            self._reply(PORT_LOG, 1, bytes([5, 0, 0]))
        elif cmd in (6, 7):  # create / append block, V2: [cmd, id, (type, id_lo, id_hi)*]
            block_id = data[1]
            variables = []
            body = data[2:]
            for i in range(0, len(body), 3):
                type_byte, index = body[i], body[i + 1] | (body[i + 2] << 8)
                variables.append((index, type_byte & 0x0F))
            if cmd == 6:
                self._blocks[block_id] = _LogBlock(block_id, variables)
            else:
                self._blocks[block_id].variables.extend(variables)
            names = tuple(".".join(LOG_VARIABLES[i]) for i, _ in variables)
            self.received.append(Received(now, "log_create", (block_id, names)))
            self._reply(PORT_LOG, 1, bytes([cmd, block_id, 0]))
        elif cmd == 3:  # start: [3, id, period in 10 ms]
            block_id, period = data[1], data[2]
            block = self._blocks.get(block_id)
            if block is None:
                self._reply(PORT_LOG, 1, bytes([3, block_id, 2]))  # ENOENT
                return
            block.period_s, block.started, block.next_send_s = period * 0.01, True, now
            self.received.append(Received(now, "log_start", (block_id, period * 10)))
            self._reply(PORT_LOG, 1, bytes([3, block_id, 0]))
        elif cmd in (4, 2):  # stop / delete
            block_id = data[1]
            block = self._blocks.get(block_id)
            if block is not None:
                block.started = False
                if cmd == 2:
                    del self._blocks[block_id]
            self._reply(PORT_LOG, 1, bytes([cmd, block_id, 0]))

    def _param_items(self) -> list[bytes]:
        return [bytes([t]) + g.encode() + b"\0" + n.encode() + b"\0" for g, n, t, _ in PARAMS]

    def _param(self, channel: int, data: bytes, now: float) -> None:
        if channel == 0:
            self._toc(PORT_PARAM, data, self._param_items())
            return
        if channel == 1:  # read V2: [id_lo, id_hi] -> [id_lo, id_hi, status, value]
            index = data[0] | (data[1] << 8)
            g, n, t, _ = PARAMS[index]
            value = self._params[f"{g}.{n}"][1]
            self._reply(PORT_PARAM, 1, bytes(data[:2]) + b"\0" + struct.pack(PARAM_PACK[t], value))
        elif channel == 2:  # write V2: [id_lo, id_hi, value] -> echo
            index = data[0] | (data[1] << 8)
            g, n, t, _ = PARAMS[index]
            (value,) = struct.unpack(PARAM_PACK[t], data[2:])
            name = f"{g}.{n}"
            self._params[name][1] = value
            self.received.append(Received(now, "param_write", (name, value)))
            if name == "kalman.resetEstimation" and value:
                self._reset_estimator(now)
            self._reply(PORT_PARAM, 2, bytes(data))

    def _generic(self, channel: int, data: bytes, now: float) -> None:
        if channel == 1:  # meta: notify setpoint stop
            self.received.append(Received(now, "notify_stop", struct.unpack("<I", data[1:5])))
            return
        kind = data[0]
        if kind == 0:  # TYPE_STOP
            self.received.append(Received(now, "stop"))
            self._motors_off()
        elif kind in (5, 10):  # hover: vx, vy, yawrate (deg/s), zDistance
            vx, vy, yawrate, z = struct.unpack("<ffff", data[1:17])
            # The legacy decoder (type 5) negates the yaw rate; type 10 does not. attitudeRate.yaw
            # is then counter-clockwise seen from above (right-handed about z up).
            yaw_rate_ccw_deg_s = -yawrate if kind == 5 else yawrate
            self.received.append(Received(now, "hover", (vx, vy, yaw_rate_ccw_deg_s, z, kind)))
            s = self.state
            s.vx_body, s.vy_body, s.yaw_rate_deg_s, s.z_target = vx, vy, yaw_rate_ccw_deg_s, z
            s.motors_on = True
            self._last_setpoint_s = now
        else:
            self.received.append(Received(now, f"generic_{kind}"))

    def _motors_off(self) -> None:
        s = self.state
        s.motors_on = False
        s.vx_body = s.vy_body = s.yaw_rate_deg_s = 0.0
        s.z_target = 0.0

    def _reset_estimator(self, now: float) -> None:
        self._reset_time_s = now
        s = self.state
        s.x = s.y = s.yaw_deg = 0.0

    # -- simulation and log streaming ---------------------------------------------------------
    def variance(self, now: float) -> float:
        age = now - self._reset_time_s
        if not self.variance_settles:
            return 0.01 + 0.01 * (math.sin(37.0 * now) + 1.0)
        return 1e-4 + 0.05 * math.exp(-age / 0.05)

    def _values(self, now: float) -> dict:
        s = self.state
        yaw = math.radians(s.yaw_deg)
        var = self.variance(now)
        return {
            "stateEstimate.x": s.x, "stateEstimate.y": s.y, "stateEstimate.z": s.z,
            "stateEstimate.roll": s.roll_deg, "stateEstimate.pitch": -s.pitch_deg, "stateEstimate.yaw": s.yaw_deg,
            "stateEstimate.vx": s.vx_body * math.cos(yaw) - s.vy_body * math.sin(yaw),
            "stateEstimate.vy": s.vx_body * math.sin(yaw) + s.vy_body * math.cos(yaw),
            "stateEstimate.vz": 0.0, "pm.vbat": self.vbat_v,
            "kalman.varPX": var, "kalman.varPY": var, "kalman.varPZ": var,
        }

    def _step(self, dt: float, now: float) -> None:
        s = self.state
        # Commander watchdog (firmware: level out after 500 ms without setpoints).
        if self._last_setpoint_s is not None and now - self._last_setpoint_s > 0.5:
            s.vx_body = s.vy_body = s.yaw_rate_deg_s = 0.0
        if not s.motors_on:
            s.z = max(0.0, s.z - 2.0 * dt)
            return
        yaw = math.radians(s.yaw_deg)
        s.x += (s.vx_body * math.cos(yaw) - s.vy_body * math.sin(yaw)) * dt
        s.y += (s.vx_body * math.sin(yaw) + s.vy_body * math.cos(yaw)) * dt
        s.yaw_deg = (s.yaw_deg + s.yaw_rate_deg_s * dt + 180.0) % 360.0 - 180.0
        s.z += (s.z_target - s.z) * min(1.0, dt / 0.05)

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(self.tick_s):
            now = time.monotonic()
            with self._lock:
                self._step(now - last, now)
                last = now
                if self.paused_logging:
                    continue
                values = None
                for block in self._blocks.values():
                    if not block.started or now < block.next_send_s:
                        continue
                    block.next_send_s = max(block.next_send_s + block.period_s, now)
                    values = values or self._values(now)
                    ms = int((now - self._boot_s) * 1000) & 0xFFFFFF
                    payload = bytes([block.block_id, ms & 0xFF, (ms >> 8) & 0xFF, ms >> 16])
                    for index, fetch in block.variables:
                        fmt, _ = LOG_FETCH[fetch]
                        value = values[".".join(LOG_VARIABLES[index])]
                        payload += struct.pack(fmt, int(value) if fmt[-1] not in "fe" else value)
                    self._reply(PORT_LOG, 2, payload)
                    self.raw_sent_to_host += 1

    # -- queries for tests --------------------------------------------------------------------
    def packets(self, kind: str) -> list[Received]:
        with self._lock:
            return [r for r in self.received if r.kind == kind]


class FakeCrtpDriver(CRTPDriver):
    """cflib link driver for ``fake://`` URIs: bytes go to and come from a :class:`FakeFirmware`."""

    def __init__(self):
        super().__init__()
        self.needs_resending = False
        self._firmware: Optional[FakeFirmware] = None

    def connect(self, uri, radio_link_statistics_callback, link_error_callback):
        if not uri.startswith("fake://"):
            raise WrongUriType("not a fake:// URI")
        firmware = _FIRMWARES.get(uri)
        if firmware is None:
            raise WrongUriType(f"no fake Crazyflie registered at {uri}")
        self._firmware = firmware
        firmware.attach(link_error_callback)

    def send_packet(self, pk):
        if self._firmware is None:
            return
        raw = bytes([pk.get_header()]) + bytes(pk.data)
        self._firmware.handle_raw(raw)

    def receive_packet(self, wait=0):
        if self._firmware is None:
            time.sleep(max(0.0, min(wait, 0.05)))
            return None
        raw = self._firmware.receive_raw(wait)
        if raw is None:
            return None
        return CRTPPacket(raw[0], list(raw[1:]))

    def get_status(self):
        return "fake"

    def get_name(self):
        return "fake"

    def scan_interface(self, address=None):
        return [[uri, ""] for uri in _FIRMWARES]

    def close(self):
        if self._firmware is not None:
            self._firmware._rx.put(None)
        self._firmware = None
