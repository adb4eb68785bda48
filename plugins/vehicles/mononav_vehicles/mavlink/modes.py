"""Which autopilot is on the other end, and its flight-mode names.

Facts from the autopilots' sources and MAVLink common.xml:
- HEARTBEAT.autopilot: MAV_AUTOPILOT_ARDUPILOTMEGA = 3, MAV_AUTOPILOT_PX4 = 12.
- ArduCopter's custom_mode is its mode number (ArduCopter/mode.h, enum class Mode::Number).
- PX4's custom_mode packs main mode in bits 16-23 and sub mode in bits 24-31
  (src/modules/commander/px4_custom_mode.h); OFFBOARD is main mode 6.
- HEARTBEAT.base_mode bit 7 (MAV_MODE_FLAG_SAFETY_ARMED = 128) is set while armed; bit 0
  (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1) says custom_mode is meaningful.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

ARDUPILOT = "ardupilot"
PX4 = "px4"
AUTOPILOTS = (ARDUPILOT, PX4)

ARDUCOPTER_MODES = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "CIRCLE": 7,
    "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16, "BRAKE": 17, "THROW": 18,
    "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21, "FLOWHOLD": 22, "FOLLOW": 23, "ZIGZAG": 24,
    "SYSTEMID": 25, "AUTOROTATE": 26, "AUTO_RTL": 27,
}

PX4_MAIN_MODES = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7,
                  "RATTITUDE": 8}
PX4_AUTO_SUB_MODES = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6, "FOLLOW_TARGET": 8,
                      "PRECLAND": 9}

# The mode MonoNav commands in, and the one it lands in, per autopilot.
GUIDED_MODE = {ARDUPILOT: "GUIDED", PX4: "OFFBOARD"}
LAND_MODE = {ARDUPILOT: "LAND", PX4: "AUTO.LAND"}


def autopilot_of(heartbeat_autopilot: int) -> Optional[str]:
    """'ardupilot', 'px4' or None for any other HEARTBEAT.autopilot value."""
    return {MAV_AUTOPILOT_ARDUPILOTMEGA: ARDUPILOT, MAV_AUTOPILOT_PX4: PX4}.get(int(heartbeat_autopilot))


def mode_name(autopilot: str, custom_mode: int) -> str:
    """The readable mode of a HEARTBEAT's custom_mode (``MODE(n)`` when unknown)."""
    custom_mode = int(custom_mode)
    if autopilot == ARDUPILOT:
        for name, number in ARDUCOPTER_MODES.items():
            if number == custom_mode:
                return name
        return f"MODE({custom_mode})"
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    main_name = next((n for n, v in PX4_MAIN_MODES.items() if v == main), f"MAIN({main})")
    if main_name == "AUTO":
        sub_name = next((n for n, v in PX4_AUTO_SUB_MODES.items() if v == sub), f"SUB({sub})")
        return f"AUTO.{sub_name}"
    return main_name


@dataclass(frozen=True)
class ModeRequest:
    """MAV_CMD_DO_SET_MODE's parameters for one mode: param1 base mode, param2 custom (main)
    mode, param3 custom sub mode (PX4), and the HEARTBEAT custom_mode that confirms it."""

    name: str
    param1: float
    param2: float
    param3: float
    custom_mode: int


def mode_request(autopilot: str, name: str) -> ModeRequest:
    """How to ask ``autopilot`` for mode ``name`` (ValueError for an unknown name)."""
    if autopilot == ARDUPILOT:
        if name not in ARDUCOPTER_MODES:
            raise ValueError(f"unknown ArduCopter mode {name!r}; known: {', '.join(ARDUCOPTER_MODES)}")
        number = ARDUCOPTER_MODES[name]
        return ModeRequest(name, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number, 0, number)
    main_name, _, sub_name = name.partition(".")
    if main_name not in PX4_MAIN_MODES or (sub_name and (main_name != "AUTO" or sub_name not in PX4_AUTO_SUB_MODES)):
        raise ValueError(f"unknown PX4 mode {name!r}; known: {', '.join(PX4_MAIN_MODES)}, "
                         + ", ".join(f"AUTO.{s}" for s in PX4_AUTO_SUB_MODES))
    main = PX4_MAIN_MODES[main_name]
    sub = PX4_AUTO_SUB_MODES[sub_name] if sub_name else 0
    return ModeRequest(name, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, (main << 16) | (sub << 24))


def custom_mode_of(autopilot: str, name: str) -> int:
    return mode_request(autopilot, name).custom_mode
