"""Cameras by name or mapping: the named cameras (core and ``mononav.cameras`` plugins) and config specs."""

from __future__ import annotations

from typing import Any, Union

import numpy as np

from .camera_models import KINECT, KINECT_HALF, MODEL_CLASSES, CameraModel, PinholeCamera

__all__ = ["NAMED_CAMERAS", "CAMERA_GROUP", "CameraSpec", "camera_names", "named_camera", "camera_from_spec",
           "camera_from_dict"]


# The generic cameras the core names itself (depth-network input cameras). A robot's own
# calibrated cameras come from its plugin through the entry-point group ``mononav.cameras``
# (name -> a CameraModel instance, or a function returning one).
NAMED_CAMERAS: dict[str, CameraModel] = {"kinect": KINECT, "kinect-320x240": KINECT_HALF}
CAMERA_GROUP = "mononav.cameras"

# A camera named in a config (one of camera_names()) or given as a mapping (camera_from_dict).
CameraSpec = Union[str, dict[str, Any]]


def _camera_entry_points() -> dict[str, Any]:
    import importlib.metadata as md

    return {ep.name: ep for ep in md.entry_points(group=CAMERA_GROUP)}


def camera_names() -> list[str]:
    """Every named camera: the core's and those plugins contribute (read from metadata only)."""
    return sorted(set(NAMED_CAMERAS) | set(_camera_entry_points()))


def named_camera(name: str) -> CameraModel:
    """The camera called ``name``; ValueError (one line, with the closest name) when unknown."""
    if name in NAMED_CAMERAS:
        return NAMED_CAMERAS[name]
    ep = _camera_entry_points().get(name)
    if ep is None:
        from .suggest import did_you_mean

        raise ValueError(f"unknown camera {name!r}{did_you_mean(name, camera_names())} "
                         f"(named cameras: {', '.join(camera_names())})")
    dist = getattr(getattr(ep, "dist", None), "metadata", {}) or {}
    who = f"camera entry point {name!r} = {ep.value!r} of {dist.get('Name', '?')}"
    try:
        value = ep.load()
        camera = value() if callable(value) and not isinstance(value, PinholeCamera) else value
    except Exception as exc:  # a third-party module failing to import
        raise ValueError(f"{who} failed to load: {type(exc).__name__}: {exc}") from None
    if not isinstance(camera, PinholeCamera):
        raise ValueError(f"{who} is a {type(camera).__name__}, expected a mononav_core.camera model")
    return camera


def camera_from_spec(spec: CameraSpec, key: str = "camera") -> CameraModel:
    """The one parser of a camera given in a config: a name (:func:`camera_names`) or a mapping
    ``{model, width, height, fx, fy, cx, cy, ...}``. ValueError starting with ``key`` (when not
    empty) when bad."""
    where = f"{key}: " if key else ""
    if isinstance(spec, PinholeCamera):
        return spec
    if isinstance(spec, str):
        try:
            return named_camera(spec)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}; or give a camera mapping") from None
    if isinstance(spec, dict):
        try:
            return camera_from_dict(spec)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}not a camera ({exc})") from None
    raise ValueError(f"{where}expected a camera name or mapping, got {type(spec).__name__}")


def camera_from_dict(data: dict[str, Any]) -> CameraModel:
    """Inverse of ``to_dict``: ``{"model": "radtan", "width": ..., ...}``."""
    data = dict(data)
    model = data.pop("model", "pinhole")
    if model not in MODEL_CLASSES:
        raise ValueError(f"unknown camera model {model!r}; expected one of {sorted(MODEL_CLASSES)}")
    for key in ("width", "height"):
        value = data.get(key)
        if isinstance(value, bool) or not (isinstance(value, (int, np.integer))
                                           or (isinstance(value, float) and value.is_integer())):
            raise ValueError(f"{key} must be a whole number of pixels, got {value!r}")
        data[key] = int(value)
    for key, value in data.items():
        if key in ("width", "height"):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not np.isfinite(value):
            raise ValueError(f"{key} must be a finite number, got {value!r}")
    return MODEL_CLASSES[model](**data)
