"""pymavlink, loaded for MAVLink 2 with the ardupilotmega dialect (which includes common.xml).

MAVLink 2 is needed for ODOMETRY (id 331 > 255); pymavlink picks the protocol version from the
MAVLINK20 environment variable when mavutil is first imported, so it is set here, before that
import (both ArduPilot and PX4 speak MAVLink 2). Imported only when a vehicle or stand-in starts.
"""

from __future__ import annotations

import os

from .errors import MavlinkError


def mavutil():
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from pymavlink import mavutil as _mavutil
    except ImportError:
        raise MavlinkError("the mavlink vehicle needs pymavlink: pip install -e plugins/vehicles[mavlink]") from None
    if not _mavutil.mavlink20():
        raise MavlinkError("pymavlink was imported for MAVLink 1 before the mavlink vehicle (MAVLINK20 unset); "
                           "set MAVLINK20=1 in the environment")
    return _mavutil


def connect(device: str, source_system: int, source_component: int, baud: int = 115200):
    """A pymavlink connection (``udpin:``, ``udpout:``, ``tcp:``, a serial device), MAVLink 2."""
    mu = mavutil()
    try:
        conn = mu.mavlink_connection(device, baud=baud, source_system=source_system,
                                     source_component=source_component, dialect="ardupilotmega", autoreconnect=True)
    except Exception as exc:  # pymavlink raises OSError, SerialException, ValueError ... with the cause
        raise MavlinkError(f"vehicle.connection: cannot open {device!r}: {type(exc).__name__}: {exc}") from None
    conn.mav.srcSystem, conn.mav.srcComponent = source_system, source_component
    return conn
