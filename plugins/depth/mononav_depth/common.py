"""Helpers every depth plugin shares: the input-camera parameter and view checks (no heavy imports)."""

from __future__ import annotations

import numpy as np

from mononav_core.camera import CameraSpec, PinholeCamera, camera_from_spec
from mononav_core.errors import InputError
from mononav_core.types import View

__all__ = ["CameraSpec", "resolve_input_camera", "validate_camera_spec", "check_view_image"]


def resolve_input_camera(spec: CameraSpec, key: str = "input_camera") -> PinholeCamera:
    """The pinhole camera a params value names; ValueError (pydantic shows it as one line) if bad."""
    return camera_from_spec(spec, key).pinhole()


def validate_camera_spec(spec: CameraSpec) -> CameraSpec:
    """Pydantic after-validator: fail at config time, not at the first frame."""
    resolve_input_camera(spec)
    return spec


def check_view_image(view: View, who: str) -> np.ndarray:
    """The view's image if it is HxWx3 uint8 matching its camera; InputError naming ``who`` otherwise."""
    image = view.image
    if not isinstance(image, np.ndarray):
        raise InputError(f"{who}: view image must be a numpy array, got {type(image).__name__}")
    expected = (*view.camera.shape, 3)
    if image.shape != expected:
        raise InputError(f"{who}: view image has shape {image.shape}; expected {expected} (HxWx3 RGB of the view camera)")
    if image.dtype != np.uint8:
        raise InputError(f"{who}: view image has dtype {image.dtype}; expected uint8 RGB")
    return image
