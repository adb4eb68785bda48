"""Camera calibration files: reading and writing the MonoNav ``intrinsics.json`` format."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .camera_models import MODEL_CLASSES, CameraModel, FisheyeCamera, PinholeCamera, RadTanCamera
from .camera_specs import camera_from_dict
from .errors import InputError
from .input_files import MAX_IMAGE_BYTES, MAX_JSON_BYTES, file_problem, read_regular_text

__all__ = ["load_intrinsics_json", "save_intrinsics_json"]


_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm")


def _image_size(image_dir: Path) -> tuple[int, int]:
    """(width, height) of the first image in ``image_dir`` (header only)."""
    from PIL import Image

    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise ValueError(f"no Width/Height keys and no image folder {image_dir} to take the size from")
    first = next((p for p in sorted(image_dir.iterdir()) if p.suffix.lower() in _IMAGE_SUFFIXES), None)
    if first is None:
        raise ValueError(f"no Width/Height keys and no images in {image_dir} to take the size from")
    problem = file_problem(first, MAX_IMAGE_BYTES)  # a FIFO would block the header read, a device never end
    if problem is not None:
        raise ValueError(f"no Width/Height keys, and the first image {first} (to take the size from) {problem}")
    with Image.open(first) as im:
        return int(im.size[0]), int(im.size[1])


def load_intrinsics_json(path: str | os.PathLike[str], width: int | None = None, height: int | None = None, model: str | None = None,
                         image_dir: str | os.PathLike[str] | None = None) -> CameraModel:
    """Read a MonoNav ``intrinsics.json`` (CameraMatrix, DistortionCoefficients, ...).

    The image size comes from the file's ``Width``/``Height`` keys, else ``width``/``height``,
    else the first image of ``image_dir`` (the original's files store no size); with none of
    them the file is refused (no 640x480 is assumed). ``Model`` (or ``model``) is pinhole,
    radtan or fisheye; without one, five coefficients are OpenCV radial-tangential and four
    OpenCV fisheye. Every error is a ValueError starting with the file name.
    """
    path = Path(path)
    try:
        try:
            text = read_regular_text(path, "file", MAX_JSON_BYTES)  # no FIFO, device or huge file
        except InputError as exc:
            raise ValueError(str(exc).removeprefix(f"{path}: file ")) from None
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        K = np.asarray(data["CameraMatrix"], dtype=np.float64)
        dist = [float(v) for v in np.asarray(data.get("DistortionCoefficients", []), dtype=np.float64).ravel()]
        if K.shape != (3, 3):
            raise ValueError(f"CameraMatrix must be 3x3, got shape {K.shape}")
        if not (np.isfinite(K).all() and np.isfinite(dist).all()):
            raise ValueError("CameraMatrix and DistortionCoefficients must be finite numbers")
        model = model or data.get("Model") or ("fisheye" if len(dist) == 4 else "radtan" if dist else "pinhole")
        if model not in MODEL_CLASSES:
            raise ValueError(f"unknown Model {model!r}; expected one of {sorted(MODEL_CLASSES)}")
        if ("Width" in data) != ("Height" in data):
            raise ValueError("give both Width and Height, or neither")
        if "Width" in data:
            size = {"width": data["Width"], "height": data["Height"]}
        elif width is not None and height is not None:
            size = {"width": width, "height": height}
        elif image_dir is not None:
            w, h = _image_size(Path(image_dir))
            size = {"width": w, "height": h}
        else:
            raise ValueError("no Width/Height keys and no images to take the size from; add \"Width\" and \"Height\"")
        base = dict(model="pinhole", **size, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
        base = camera_from_dict(base).to_dict()  # validates sizes and numbers
        base.pop("model")
        if model == "fisheye":
            k = (dist + [0.0] * 4)[:4]
            return FisheyeCamera(**base, k1=k[0], k2=k[1], k3=k[2], k4=k[3])
        if model == "radtan":
            k = (dist + [0.0] * 5)[:5]
            return RadTanCamera(**base, k1=k[0], k2=k[1], p1=k[2], p2=k[3], k3=k[4])
        return PinholeCamera(**base)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, ValueError, TypeError) as exc:
        what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{path}: not a MonoNav intrinsics.json ({what})") from None


def save_intrinsics_json(camera: CameraModel, path: str | os.PathLike[str], rms: float | None = None, extra: dict[str, Any] | None = None) -> None:
    """Write a camera in the MonoNav ``intrinsics.json`` format (plus Width/Height/Model keys)."""
    dist = getattr(camera, "distortion", np.zeros(0))
    data = {
        "RMS": rms,
        "CameraMatrix": camera.K.tolist(),
        "DistortionCoefficients": [float(v) for v in dist],
        "Width": camera.width,
        "Height": camera.height,
        "Model": camera.model,
    }
    data.update(extra or {})
    Path(path).write_text(json.dumps(data, indent=4))
