"""The MAVLink vehicle (entry point ``mavlink``): ArduPilot (GUIDED) and PX4 (OFFBOARD)
multicopters through pymavlink; see docs/mavlink.md.

Importing this package is cheap: pymavlink and OpenCV are imported when the vehicle starts.
``python -m mononav_vehicles.mavlink.standin`` runs the autopilot stand-in on its own.
"""

from .vehicle import MavlinkVehicle

__all__ = ["MavlinkVehicle"]
