"""Checks and conversions both live vehicles' params (Crazyflie, MAVLink) make on what the
config says: 3-vectors, the geofence box, and where ``camera_source`` points."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Sequence, Union

__all__ = ["check_geofence", "resolve_camera_source", "vector3"]


def vector3(v: Optional[Sequence[float]]) -> Optional[list[float]]:
    """Three finite numbers as floats (None passes: a disabled box corner)."""
    if v is None:
        return v
    if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
        raise ValueError("expected three finite numbers [x, y, z] in metres")
    return [float(x) for x in v]


def check_geofence(lo: Optional[Sequence[float]], hi: Optional[Sequence[float]], height_m: float) -> None:
    """The geofence box (``geofence_min_m`` / ``geofence_max_m``): both corners or neither, the
    min corner below the max on every axis, and the flight height inside it; ValueError otherwise."""
    if (lo is None) != (hi is None):
        raise ValueError("geofence_min_m and geofence_max_m must both be set or both be null")
    if lo is None or hi is None:
        return
    if not all(a < b for a, b in zip(lo, hi)):
        raise ValueError(f"geofence_min_m {lo} must be below geofence_max_m {hi} on every axis")
    if not (lo[2] < height_m < hi[2]):
        raise ValueError(f"height_m {height_m} lies outside the geofence z range [{lo[2]}, {hi[2]}]")


def resolve_camera_source(source: Union[int, str], config_dir: Path, pipelines: bool = False) -> Union[int, str]:
    """A device index, a URL (and with ``pipelines`` a GStreamer pipeline, ``... ! appsink``) as
    written, or a file path resolved against the config folder."""
    if isinstance(source, int):
        return source
    if source.strip().lstrip("-").isdigit():
        return int(source)
    if "://" in source or (pipelines and "!" in source):
        return source
    path = Path(source).expanduser()
    return str(path if path.is_absolute() else (Path(config_dir) / path))
