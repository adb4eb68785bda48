"""The camera model of a real vehicle from its config: a calibration file, or a named camera.

Shared by the Crazyflie and MAVLink vehicles (``vehicle.intrinsics_path`` / ``vehicle.camera_name``).
"""

from __future__ import annotations

from typing import Optional

from mononav_core.camera import CameraModel, camera_from_spec, load_intrinsics_json
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context

__all__ = ["camera_from_params"]


def camera_from_params(intrinsics_path: Optional[str], camera_name: str, capture_width: Optional[int],
                       capture_height: Optional[int], context: Context) -> CameraModel:
    """``intrinsics_path`` (resolved against the config) when set, else ``camera_name``;
    a ConfigError naming the key otherwise."""
    if intrinsics_path is not None:
        try:
            # The original's intrinsics.json has no size: the capture size when asked for.
            return load_intrinsics_json(context.resolve_path(intrinsics_path), width=capture_width, height=capture_height)
        except ValueError as exc:
            raise ConfigError(f"vehicle.intrinsics_path: {exc}") from None
    try:
        return camera_from_spec(camera_name, "vehicle.camera_name")
    except ValueError as exc:
        raise ConfigError(f"{exc} (or set vehicle.intrinsics_path)") from None
