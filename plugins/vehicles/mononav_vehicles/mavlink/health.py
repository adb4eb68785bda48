"""Is the autopilot's estimate good enough to fly on? (EKF_STATUS_REPORT / ESTIMATOR_STATUS)

Both messages carry a bit field whose low bits mean the same (ardupilotmega.xml EKF_STATUS_FLAGS,
common.xml ESTIMATOR_STATUS_FLAGS): 1 attitude, 2 horizontal velocity, 4 vertical velocity,
8 horizontal position (relative), 16 horizontal position (absolute), 32 vertical position
(absolute), 64 vertical position (above ground), 128 constant-position mode (no position
aiding: the filter only holds a fixed position). EKF_STATUS_FLAGS has 1024 = uninitialised and
32768 = GPS glitching; ESTIMATOR_STATUS_FLAGS has 1024 = GPS glitch, 2048 = accelerometer error.

Indoors a vehicle navigates on a relative position (optical flow, visual odometry), so the
position we need is the relative horizontal one, not GPS.
"""

from __future__ import annotations

from typing import Optional

ATTITUDE = 1
VELOCITY_HORIZ = 2
VELOCITY_VERT = 4
POS_HORIZ_REL = 8
POS_HORIZ_ABS = 16
POS_VERT_ABS = 32
POS_VERT_AGL = 64
CONST_POS_MODE = 128

EKF_UNINITIALIZED = 1024
EKF_GPS_GLITCHING = 32768
ESTIMATOR_GPS_GLITCH = 1024
ESTIMATOR_ACCEL_ERROR = 2048

REQUIRED = {ATTITUDE: "attitude", VELOCITY_HORIZ: "horizontal velocity", VELOCITY_VERT: "vertical velocity",
            POS_HORIZ_REL: "relative horizontal position"}
# A vertical position of either kind will do.
VERTICAL = POS_VERT_ABS | POS_VERT_AGL


def estimate_problem(flags: int, source: str) -> Optional[str]:
    """None when the estimate has everything we fly on, else what is missing or wrong.

    ``source``: 'EKF_STATUS_REPORT' (ArduPilot) or 'ESTIMATOR_STATUS' (PX4)."""
    flags = int(flags)
    missing = [name for bit, name in REQUIRED.items() if not flags & bit]
    if not flags & VERTICAL:
        missing.append("vertical position")
    bad = []
    if flags & CONST_POS_MODE:
        bad.append("constant-position mode (no position aiding)")
    if source == "EKF_STATUS_REPORT" and flags & EKF_UNINITIALIZED:
        bad.append("uninitialised")
    if source == "ESTIMATOR_STATUS" and flags & ESTIMATOR_ACCEL_ERROR:
        bad.append("accelerometer error")
    if not missing and not bad:
        return None
    parts = ([f"no {', '.join(missing)}"] if missing else []) + bad
    return f"{source} flags 0x{flags:04x}: {'; '.join(parts)}"


GOOD_FLAGS = ATTITUDE | VELOCITY_HORIZ | VELOCITY_VERT | POS_HORIZ_REL | POS_VERT_ABS | POS_VERT_AGL
