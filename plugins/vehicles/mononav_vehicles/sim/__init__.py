"""The simulator vehicle ``sim``: procedural indoor worlds, a ray-cast fish-eye camera,
Crazyflie hover-setpoint dynamics, drifting odometry and exact collisions.

Importing this package is light; Open3D is imported when a vehicle is built.
"""

from .vehicle import SimVehicle

__all__ = ["SimVehicle"]
