"""The camera a vehicle carries and how it is mounted, fixed when the vehicle is built.

Every vehicle of this distribution (sim, dataset, Crazyflie, MAVLink) answers
``Vehicle.camera`` and ``Vehicle.T_body_camera`` the same way, from what its ``__init__``
set; :class:`MountedCamera` is that one answer.
"""

from __future__ import annotations

import numpy as np

from mononav_core.camera import CameraModel

__all__ = ["MountedCamera"]


class MountedCamera:
    """A vehicle mixin (listed before ``Vehicle``): ``camera`` and ``T_body_camera`` return
    ``self._camera`` and ``self._T_body_camera``, which the vehicle's ``__init__`` sets."""

    _camera: CameraModel
    _T_body_camera: np.ndarray

    @property
    def camera(self) -> CameraModel:
        return self._camera

    @property
    def T_body_camera(self) -> np.ndarray:
        return self._T_body_camera
