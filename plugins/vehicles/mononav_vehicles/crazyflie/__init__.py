"""The Crazyflie 2.1 vehicle (entry point ``crazyflie``); see docs/crazyflie.md.

Importing this package is cheap: cflib and OpenCV are imported when the vehicle starts.
"""

from .vehicle import CrazyflieVehicle

__all__ = ["CrazyflieVehicle"]
