"""The ``vehicles`` template of ``mononav new-plugin``: a kinematic simulator vehicle (placeholders: see the package)."""

__all__ = ["VEHICLE"]

VEHICLE = {
    "$package/__init__.py": '''"""$dist: the ``$name`` vehicle (a kinematic simulator over a checkered floor)."""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from mononav_core.camera import PinholeCamera
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import Params, Vehicle
from mononav_core.types import Frame, Observation, StepEvents, VehicleState

__all__ = ["${cls}Vehicle"]


class ${cls}Params(Params):
    width_px: int = Field(160, ge=16, le=4096, description="Camera image width.")
    height_px: int = Field(120, ge=16, le=4096, description="Camera image height.")
    hfov_deg: float = Field(90.0, gt=10, lt=170, description="Horizontal field of view of the pinhole camera.")
    frame_period_s: float = Field(0.1, gt=0, le=2.0, description="A new frame every this many simulated seconds.")
    takeoff_height_m: float = Field(0.4, gt=0, le=3.0, description="Height after start().")
    square_m: float = Field(0.5, gt=0, description="Edge of the floor's checker squares.")


class ${cls}Vehicle(Vehicle):
    """A point body flying each hover setpoint exactly (constant body velocity and yaw rate for
    its duration, the height reached at its end) on a simulated clock, with a forward pinhole
    camera that sees a checkered floor (z = 0) under a grey sky. No obstacles, no ground truth:
    replace ``apply`` and ``_render`` with your robot's link, keeping the contract."""

    Params = ${cls}Params

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        p = self.params
        f = 0.5 * p.width_px / math.tan(math.radians(p.hfov_deg) / 2)
        self._camera = PinholeCamera(width=p.width_px, height=p.height_px, fx=f, fy=f,
                                     cx=(p.width_px - 1) / 2, cy=(p.height_px - 1) / 2)
        self._rays = self._camera.ray_directions()  # (H, W, 3) unit rays, camera frame
        self._t = 0.0
        self._x = self._y = self._z = self._yaw = 0.0
        self._velocity = np.zeros(3)
        self._yaw_rate = 0.0
        self._next_frame_s = 0.0
        self._frames = 0
        self.landed = self.closed = False

    @property
    def camera(self) -> PinholeCamera:
        return self._camera

    @property
    def is_simulated(self) -> bool:
        return True

    def clock_s(self) -> float:
        return self._t

    def _state(self) -> VehicleState:
        return VehicleState(self._t, pose_2d(self._x, self._y, self._z, self._yaw), self._velocity.copy(), self._yaw_rate)

    def start(self) -> VehicleState:
        self._z = self.params.takeoff_height_m
        self.landed = False
        return self._state()

    def _render(self, T_world_camera: np.ndarray) -> np.ndarray:
        dirs = self._rays @ T_world_camera[:3, :3].T
        origin = T_world_camera[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -origin[2] / dirs[..., 2]
        hit = np.isfinite(s) & (s > 0)
        x = origin[0] + s * dirs[..., 0]
        y = origin[1] + s * dirs[..., 1]
        q = self.params.square_m
        checker = (np.floor(np.where(hit, x, 0) / q) + np.floor(np.where(hit, y, 0) / q)) % 2
        image = np.full(dirs.shape[:2] + (3,), 170, dtype=np.uint8)  # the sky
        image[hit] = np.where(checker[hit, None] > 0, [200, 190, 160], [60, 70, 90]).astype(np.uint8)
        return image

    def observe(self) -> Observation:
        state = self._state()
        if self._t + 1e-12 < self._next_frame_s:
            return Observation(state)
        T_world_camera = state.T_world_body @ self.T_body_camera
        frame = Frame(self._render(T_world_camera), self._camera, self._t, T_world_camera, self._frames)
        self._frames += 1
        self._next_frame_s = self._t + self.params.frame_period_s
        return Observation(state, frame)

    def apply(self, setpoint) -> StepEvents:
        T, w = setpoint.duration_s, setpoint.yaw_rate_rad_s
        vx, vy = setpoint.vx_m_s, setpoint.vy_m_s
        if abs(w * T) < 1e-12:
            dx, dy = vx * T, vy * T
        else:  # the exact displacement of a constant body velocity while yawing at w
            s, c = math.sin(w * T), math.cos(w * T)
            dx, dy = (vx * s + vy * (c - 1.0)) / w, (vx * (1.0 - c) + vy * s) / w
        cp, sp = math.cos(self._yaw), math.sin(self._yaw)
        self._x += cp * dx - sp * dy
        self._y += sp * dx + cp * dy
        self._z = setpoint.height_m
        self._yaw = math.remainder(self._yaw + w * T, 2 * math.pi)
        self._velocity = np.array([vx, vy, 0.0])
        self._yaw_rate = w
        self._t += T
        return StepEvents()

    def hover(self, duration_s: float = 0.5) -> None:
        self._velocity[:] = 0.0
        self._yaw_rate = 0.0
        self._t += max(0.0, float(duration_s))

    def land(self) -> None:
        self.hover(0.0)
        self._t += self._z / 0.5  # descends at 0.5 m/s
        self._z = 0.0
        self.landed = True

    def close(self) -> None:
        self.closed = True
''',
    "tests/test_contract.py": '''"""The core's vehicle contract, run against ${cls}Vehicle."""

import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.vehicles import VehicleContract
from $package import ${cls}Vehicle


class Test${cls}Contract(VehicleContract):
    @pytest.fixture
    def make_vehicle(self):
        return lambda: ${cls}Vehicle(${cls}Vehicle.Params(), Context(seed=0))
''',
}
