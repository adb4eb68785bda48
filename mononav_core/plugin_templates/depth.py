"""The ``depth`` template of ``mononav new-plugin``: a floor-plane depth estimator (placeholders: see the package)."""

__all__ = ["DEPTH"]

DEPTH = {
    "$package/__init__.py": '''"""$dist: the ``$name`` depth estimator (a flat floor seen from the view's pose)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydantic import Field

from mononav_core.errors import InputError
from mononav_core.interfaces import DepthEstimator, Params
from mononav_core.types import DepthImage, View

__all__ = ["${cls}Depth"]


class ${cls}Params(Params):
    floor_z_m: float = Field(0.0, description="World height of the floor.")
    max_depth_m: float = Field(10.0, gt=0, description="Depth beyond this is NaN (no estimate).")


class ${cls}Depth(DepthEstimator):
    """Depth of the floor plane z = floor_z_m for every ray that meets it in front of the camera
    within ``max_depth_m``; NaN elsewhere (walls and sky are not modelled: replace ``estimate``
    with a real model, keeping its checks and output contract)."""

    Params = ${cls}Params

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        image = view.image
        if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape != (*view.camera.shape, 3):
            shape = getattr(image, "shape", None)
            raise InputError(f"$name: view image must have shape {(*view.camera.shape, 3)}, got {shape}")
        if image.dtype != np.uint8:
            raise InputError(f"$name: view image must be uint8 RGB, got dtype {image.dtype}")
        rays = view.camera.ray_directions()  # (H, W, 3) unit rays, camera frame
        R, t = view.T_world_camera[:3, :3], view.T_world_camera[:3, 3]
        down = rays @ R.T  # world directions
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (self.params.floor_z_m - t[2]) / down[..., 2]  # distance along the ray to the floor
        z_depth = s * rays[..., 2]
        ok = np.isfinite(s) & (s > 0) & (z_depth > 0) & (z_depth <= self.params.max_depth_m)
        depth = np.where(ok, z_depth, np.nan).astype(np.float32)
        return DepthImage(depth, view.camera)
''',
    "tests/test_contract.py": '''"""The core's depth-estimator contract, run against ${cls}Depth."""

import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.depth import DepthEstimatorContract
from $package import ${cls}Depth


class Test${cls}Contract(DepthEstimatorContract):
    @pytest.fixture
    def estimator(self):
        return ${cls}Depth(${cls}Depth.Params(), Context(seed=1))

    @pytest.fixture
    def make_estimator(self):
        return lambda: ${cls}Depth(${cls}Depth.Params(), Context(seed=1))
''',
}
