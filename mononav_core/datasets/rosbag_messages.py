"""ROS messages as our data: type names, CameraInfo as a camera model, images as RGB, depth as metres."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ..camera import CameraModel, FisheyeCamera, PinholeCamera, RadTanCamera
from ..errors import InputError

__all__ = ["IMAGE", "COMPRESSED_IMAGE", "CAMERA_INFO", "ODOMETRY", "POSE_STAMPED", "POSE_COV_STAMPED", "TF",
           "POSE_TYPES", "IMAGE_TYPES", "camera_from_camera_info", "decode_image", "decode_depth"]


# Message type names as rosbags spells them for ROS 1 and ROS 2 alike.
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV_STAMPED)
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
_COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
_DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


def camera_from_camera_info(info: Any, where: str = "CameraInfo") -> CameraModel:
    """Our camera model of a sensor_msgs/CameraInfo (facts from its message definition).

    ``K`` holds fx, cx / fy, cy of the raw image; ``D`` the distortion of ``distortion_model``:
    ``plumb_bob`` (k1 k2 t1 t2 k3, OpenCV's radial-tangential) -> RadTanCamera,
    ``rational_polynomial`` only when k4..k6 are zero (then the same), ``equidistant`` (k1..k4,
    OpenCV's fisheye) -> FisheyeCamera; no coefficients -> PinholeCamera. Binning and an ROI
    other than the full image are refused (the images would not match K)."""
    K = np.asarray(getattr(info, "k", getattr(info, "K", None)), dtype=np.float64).reshape(-1)
    D = [float(v) for v in np.asarray(getattr(info, "d", getattr(info, "D", [])), dtype=np.float64).reshape(-1)]
    width, height = int(info.width), int(info.height)
    model = (info.distortion_model or "").strip()
    if K.size != 9 or width <= 0 or height <= 0 or not (K[0] > 0 and K[4] > 0):
        raise InputError(f"{where}: uncalibrated camera (K = {K.tolist()}, size {width}x{height}); "
                         "calibrate the camera or give an intrinsics.json (vehicle.intrinsics)")
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(D))):
        raise InputError(f"{where}: K or D holds NaN or inf")
    binning = (int(getattr(info, "binning_x", 0)), int(getattr(info, "binning_y", 0)))
    if any(b > 1 for b in binning):
        raise InputError(f"{where}: binning {binning[0]}x{binning[1]} is not supported; record unbinned images")
    roi = getattr(info, "roi", None)
    if roi is not None and int(roi.width) and (int(roi.width), int(roi.height)) != (width, height):
        raise InputError(f"{where}: a region of interest ({roi.width}x{roi.height} at {roi.x_offset},{roi.y_offset}) "
                         "is not supported; record full images")
    base = dict(width=width, height=height, fx=K[0], fy=K[4], cx=K[2], cy=K[5])
    if not any(D):
        return PinholeCamera(**base)
    if model == "plumb_bob" or (model == "rational_polynomial" and not any(D[5:8])):
        k = (D + [0.0] * 5)[:5]
        return RadTanCamera(**base, k1=k[0], k2=k[1], p1=k[2], p2=k[3], k3=k[4])
    if model in ("equidistant", "fisheye"):
        k = (D + [0.0] * 4)[:4]
        return FisheyeCamera(**base, k1=k[0], k2=k[1], k3=k[2], k4=k[3])
    raise InputError(f"{where}: distortion_model {model!r} with D = {D} is not supported "
                     "(expected plumb_bob, equidistant, or rational_polynomial with k4..k6 = 0)")


def decode_image(msg: Any, msgtype: str, where: str) -> np.ndarray:
    """A camera message as HxWx3 uint8 RGB, or InputError naming the message and its encoding."""
    if msgtype == COMPRESSED_IMAGE:
        fmt = (msg.format or "").lower()
        if "compresseddepth" in fmt or (fmt and not any(k in fmt for k in ("jpeg", "jpg", "png"))):
            raise InputError(f"{where}: unsupported CompressedImage format {msg.format!r} (expected jpeg or png)")
        data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
        if data.size == 0:  # OpenCV raises on an empty buffer
            raise InputError(f"{where}: empty CompressedImage (0 bytes of data)")
        image = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{where}: CompressedImage data does not decode as {msg.format or 'JPEG/PNG'}")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    encoding = msg.encoding
    if encoding not in _COLOUR_ENCODINGS:
        raise InputError(f"{where}: unsupported image encoding {encoding!r} (expected one of {', '.join(_COLOUR_ENCODINGS)})")
    channels = 1 if encoding == "mono8" else (4 if encoding in ("rgba8", "bgra8") else 3)
    pixels = _rows(msg, channels, np.dtype(np.uint8), where)
    if channels == 1:
        return np.repeat(pixels[..., None], 3, axis=2)
    if encoding.startswith("bgr"):
        pixels = pixels[..., 2::-1]
    return np.ascontiguousarray(pixels[..., :3])


def _rows(msg: Any, channels: int, dtype: np.dtype[Any], where: str) -> np.ndarray:
    """The pixel array of a sensor_msgs/Image, honouring ``step`` (row padding) and endianness."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row = width * channels * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < row or data.size < step * height or height <= 0 or width <= 0:
        raise InputError(f"{where}: image data ({data.size} bytes, step {step}) does not hold "
                         f"{width}x{height} {msg.encoding} pixels")
    rows = data[: step * height].reshape(height, step)[:, :row]
    dtype = dtype.newbyteorder(">" if msg.is_bigendian else "<") if dtype.itemsize > 1 else dtype
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    return pixels[..., 0] if channels == 1 else pixels


def decode_depth(msg: Any, msgtype: str, where: str) -> np.ndarray:
    """A depth Image as HxW float32 metres, NaN = no depth (0, NaN or inf in the message)."""
    if msgtype != IMAGE:
        raise InputError(f"{where}: depth must be a sensor_msgs/Image (16UC1 or 32FC1), got {msgtype}")
    if msg.encoding in ("16UC1", "mono16"):
        mm = _rows(msg, 1, np.dtype(np.uint16), where)
        depth = mm.astype(np.float32) / np.float32(1000.0)  # REP 118: 16-bit depth is millimetres
        depth[mm == 0] = np.nan
        return depth
    if msg.encoding == "32FC1":
        depth = _rows(msg, 1, np.dtype(np.float32), where).astype(np.float32)
        depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
        return depth
    raise InputError(f"{where}: unsupported depth encoding {msg.encoding!r} (expected one of {', '.join(_DEPTH_ENCODINGS)})")
