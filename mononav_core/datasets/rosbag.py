"""Reading ROS bags: rosbag2 (sqlite3 or MCAP storage, a folder or a single .db3/.mcap file) and
ROS 1 ``.bag`` files, with the pure-Python ``rosbags`` library (no ROS install; imported only
when a bag is read, so a core-only install without the ``rosbag`` extra still works).

What is read (topics chosen by :class:`RosbagOptions` or detected, see :func:`choose_topics`):
- a camera: ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8) or
  ``sensor_msgs/CompressedImage`` (JPEG / PNG), with its ``sensor_msgs/CameraInfo``
  (``plumb_bob`` -> :class:`RadTanCamera`, ``equidistant`` -> :class:`FisheyeCamera`; see
  :func:`camera_from_camera_info`);
- a pose source: ``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped`` /
  ``PoseWithCovarianceStamped``, or TF (``/tf`` + ``/tf_static``) between two named frames;
- optionally a depth topic registered to the camera (``16UC1`` millimetres or ``32FC1`` metres,
  as ``aligned_depth_to_color`` topics are).

Time: frames are stamped with their header stamps (``stamps: header``; ``receive`` uses the
time the recorder logged them). Each frame's pose is interpolated (linear position, slerp
rotation) between the two pose samples around it when both lie within ``max_difference_s``,
else it takes the nearest sample within it; a frame with none is dropped (counted in
``Recording.info``). Depth is associated one to one by nearest stamp within the same tolerance
(as TUM's associate.py). Frames whose stamps go back in time, and gaps longer than
``max_gap_s`` (a clock jump), are errors (``lenient``: dropped / the longest run kept).

Frames: see :mod:`mononav_core.datasets.ros_frames`. The camera pose is
``T_world_camera = T_world_rosworld @ T_rosworld_body(t) @ T_body_camera`` with
``T_body_camera`` from ``/tf_static`` (body frame -> the CameraInfo's frame_id) when the bag
has that chain, else the given default mount (a forward camera); a pose source that already
is the optical camera frame skips it.

Frames load lazily: the index holds, per frame, where its message is (topic, log time and
ordinal) and a pose; images and depth are read from the bag when a frame is loaded, through
one reader opened on first use. Reading never writes: the bag is only opened for reading.
"""

from __future__ import annotations

import os
import struct
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, Optional

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..camera import CameraModel, FisheyeCamera, PinholeCamera, RadTanCamera
from ..errors import InputError
from ..frames import T_BODY_CAMERA_FORWARD
from ..geometry import invert, make_transform
from .files import MiB, file_problem
from .recording import RecordedFrame, Recording, check_pose_track, skip_or_raise
from .ros_frames import ROS_WORLD_MODES, T_world_ros_world, ros_pose_to_matrix, transform_from_ros

__all__ = ["ROSBAG_SUFFIXES", "DEFAULT_MAX_DIFFERENCE_S", "DEFAULT_MAX_GAP_S", "IMAGE", "COMPRESSED_IMAGE",
           "CAMERA_INFO", "ODOMETRY", "POSE_STAMPED", "POSE_COV_STAMPED", "TF", "RosbagOptions", "is_rosbag",
           "camera_from_camera_info", "choose_topics", "decode_image", "decode_depth", "read_rosbag",
           "BagFrame", "list_topics"]

ROSBAG_SUFFIXES = (".bag", ".mcap", ".db3")
DEFAULT_MAX_DIFFERENCE_S = 0.05
DEFAULT_MAX_GAP_S = 5.0

# Message type names as rosbags spells them for ROS 1 and ROS 2 alike.
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
_POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV_STAMPED)
_IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
_COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8")
_DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


class RosbagOptions(BaseModel):
    """How a bag is read (the ``dataset`` vehicle's ``ros`` section). Topics left null are detected."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    image_topic: Optional[str] = Field(None, description="Camera topic (sensor_msgs/Image or CompressedImage); null: the only one.")
    camera_info_topic: Optional[str] = Field(None, description="Its sensor_msgs/CameraInfo; null: the camera_info beside the image topic.")
    pose_topic: Optional[str] = Field(None, description="nav_msgs/Odometry or geometry_msgs/PoseStamped(WithCovariance); null: the only one, unless tf_frames is set.")
    tf_frames: Optional[tuple[str, str]] = Field(None, description="Pose from TF instead: [parent, child], e.g. [odom, base_link].")
    depth_topic: Optional[str] = Field("auto", description="Depth registered to the camera (16UC1 mm or 32FC1 m); 'auto': the only depth Image topic; null: none.")
    pose_frame: Literal["auto", "body", "camera"] = Field(
        "auto", description="What the pose is of: the body (FLU, REP 103) or the optical camera; auto: camera when its frame is the CameraInfo's frame.")
    body_frame: str = Field("base_link", description="Body frame for the camera mount lookup in /tf_static when the pose source does not name it.")
    world: Literal["first_pose", "ros"] = Field("first_pose", description="first_pose: origin and heading of the first body pose (height kept); ros: the bag's world frame.")
    stamps: Literal["header", "receive"] = Field("header", description="Time of a message: its header stamp, or when the recorder received it.")
    max_difference_s: float = Field(DEFAULT_MAX_DIFFERENCE_S, gt=0, description="Largest camera/pose/depth time difference to associate.")
    max_gap_s: float = Field(DEFAULT_MAX_GAP_S, gt=0, description="A longer gap between camera frames is a clock jump.")
    pose_is_ground_truth: bool = Field(False, description="The poses come from motion capture (true_state), not the robot's estimate.")


def is_rosbag(path) -> bool:
    """A rosbag2 folder (metadata.yaml) or a .bag / .mcap / .db3 file."""
    path = Path(path)
    if path.is_dir():
        return os.path.lexists(path / "metadata.yaml")
    # A bag name that is a FIFO or a device is still a bag to refuse (by _storage_problem), naming it.
    return os.path.lexists(path) and path.suffix.lower() in ROSBAG_SUFFIXES


_MAX_METADATA_BYTES = 16 * MiB


def _storage_problem(path: Path) -> Optional[str]:
    """Why the bag's files must not be opened (one line naming the file), or None: every file of
    it must be a regular file (a FIFO blocks the reader for ever, /dev/zero is read without end);
    metadata.yaml is also bounded in size. The storage files themselves are not (bags are large)."""
    if not path.is_dir():
        problem = file_problem(path, 1 << 62)
        return None if problem is None else f"{path}: bag file {problem}"
    problem = file_problem(path / "metadata.yaml", _MAX_METADATA_BYTES)
    if problem is not None:
        return f"{path / 'metadata.yaml'}: {problem}"
    for member in sorted(path.iterdir()):
        if member.suffix.lower() in ROSBAG_SUFFIXES or member.suffix.lower() in (".zstd", ".zst"):
            problem = file_problem(member, 1 << 62)
            if problem is not None:
                return f"{member}: bag storage file {problem}"
    return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def _topics_line(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} ({m.replace('/msg/', '/')})" for t, m in sorted(topics.items())) or "none"


# -- camera ----------------------------------------------------------------------------------------


def camera_from_camera_info(info, where: str = "CameraInfo") -> CameraModel:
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


# -- decoding --------------------------------------------------------------------------------------


def decode_image(msg, msgtype: str, where: str) -> np.ndarray:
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


def _rows(msg, channels: int, dtype: np.dtype, where: str) -> np.ndarray:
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


def decode_depth(msg, msgtype: str, where: str) -> np.ndarray:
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


# -- the bag ---------------------------------------------------------------------------------------


def _open_reader(path: Path):
    """An opened rosbags AnyReader, or InputError saying why the bag cannot be read."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError(f"{path}: reading ROS bags needs the rosbags package; "
                         "install it with: pip install 'mononav[rosbag]'") from None
    problem = _storage_problem(path)
    if problem is not None:
        raise InputError(problem)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # the library's errors differ by storage; every one means the same to a user
        raise InputError(f"{path}: cannot read the bag ({_one_line(exc)})") from None
    return reader


def list_topics(path) -> dict[str, str]:
    """topic -> message type of a bag."""
    reader = _open_reader(Path(path))
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


class _BagSource:
    """One bag opened for reading on first use and shared by a recording's frames."""

    def __init__(self, path: Path):
        self.path = path
        self._reader = None
        self._lock = threading.Lock()

    def __getstate__(self):  # a recording sent to another process reopens the bag there
        return {"path": self.path}

    def __setstate__(self, state):
        self.__init__(state["path"])

    def reader(self):
        if self._reader is None:
            self._reader = _open_reader(self.path)
        return self._reader

    def message(self, topic: str, log_time_ns: int, ordinal: int):
        """The message of ``topic`` logged at ``log_time_ns`` (the ``ordinal``-th at that time), deserialized."""
        with self._lock:
            reader = self.reader()
            connections = [c for c in reader.connections if c.topic == topic]
            try:
                found = 0
                for connection, _, raw in reader.messages(connections, start=log_time_ns, stop=log_time_ns + 1):
                    if found == ordinal:
                        return reader.deserialize(raw, connection.msgtype), connection.msgtype
                    found += 1
            except InputError:
                raise
            except Exception as exc:
                raise InputError(f"{self.path}: {topic} at {log_time_ns * 1e-9:.6f} s: cannot read the message "
                                 f"({_one_line(exc)})") from None
        raise InputError(f"{self.path}: {topic}: no message at {log_time_ns * 1e-9:.6f} s (the bag changed since it was read?)")

    def close(self) -> None:
        with self._lock:
            if self._reader is not None:
                try:
                    self._reader.close()
                finally:
                    self._reader = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


@dataclass(frozen=True)
class BagFrame(RecordedFrame):
    """A frame whose image (and depth) are messages in a bag; ``image_path`` / ``depth_path`` name the bag."""

    source: Any = field(default=None, repr=False, compare=False)
    image_topic: str = ""
    image_key: tuple[int, int] = (0, 0)  # (log time ns, ordinal at that time)
    depth_topic: Optional[str] = None
    depth_key: Optional[tuple[int, int]] = None

    def _where(self, topic: str, key) -> str:
        return f"{self.source.path}: {topic} message at {key[0] * 1e-9:.6f} s"

    def load_image(self) -> np.ndarray:
        msg, msgtype = self.source.message(self.image_topic, *self.image_key)
        return decode_image(msg, msgtype, self._where(self.image_topic, self.image_key))

    def load_depth_image(self) -> np.ndarray:
        """Depth is registered to the camera, so its matching image is the frame's own."""
        if self.depth_key is None:
            raise InputError(f"frame {self.index}: the recording has no image matching its depth")
        return self.load_image()

    def load_depth(self) -> Optional[np.ndarray]:
        if self.depth_key is None:
            return None
        msg, msgtype = self.source.message(self.depth_topic, *self.depth_key)
        return decode_depth(msg, msgtype, self._where(self.depth_topic, self.depth_key))


# -- choosing topics -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Topics:
    image: str
    camera_info: Optional[str]
    pose: Optional[str]
    depth: Optional[str]


def _of_types(topics: dict[str, str], types) -> list[str]:
    return sorted(t for t, m in topics.items() if m in types)


def _is_depth_name(topic: str) -> bool:
    return "depth" in topic.lower()


def _camera_namespace(topic: str) -> str:
    """/camera/color/image_raw/compressed -> /camera/color (image_transport adds /compressed)."""
    parts = topic.rstrip("/").split("/")
    if parts and parts[-1] in ("compressed", "theora", "compressedDepth"):
        parts = parts[:-1]
    return "/".join(parts[:-1])


def choose_topics(topics: dict[str, str], options: RosbagOptions, where: str) -> Topics:
    """The camera, camera_info, pose and depth topics: the chosen ones (checked to exist with a
    usable type) or the detected ones. Every failure is one line listing the bag's topics."""
    present = f"topics in the bag: {_topics_line(topics)}"

    def check(topic: str, types, key: str) -> str:
        if topic not in topics:
            raise InputError(f"{where}: {key} {topic!r} is not in the bag; {present}")
        if topics[topic] not in types:
            raise InputError(f"{where}: {key} {topic!r} is a {topics[topic]}, expected {' or '.join(types)}")
        return topic

    if options.image_topic is not None:
        image = check(options.image_topic, _IMAGE_TYPES, "image_topic")
    else:
        cameras = [t for t in _of_types(topics, _IMAGE_TYPES) if not _is_depth_name(t)]
        if not cameras:
            raise InputError(f"{where}: no camera topic (sensor_msgs/Image or CompressedImage); {present}")
        if len(cameras) > 1:
            raise InputError(f"{where}: several camera topics ({', '.join(cameras)}); choose one with "
                             f"--image-topic or vehicle.ros.image_topic")
        image = cameras[0]

    if options.camera_info_topic is not None:
        info = check(options.camera_info_topic, (CAMERA_INFO,), "camera_info_topic")
    else:
        infos = _of_types(topics, (CAMERA_INFO,))
        beside = [t for t in infos if _camera_namespace(t) == _camera_namespace(image)]
        colour = [t for t in infos if not _is_depth_name(t)]
        info = beside[0] if beside else (colour[0] if len(colour) == 1 else None)
        if info is None and len(colour) > 1:
            raise InputError(f"{where}: several camera_info topics ({', '.join(colour)}) and none beside {image}; "
                             "choose one with --camera-info-topic or vehicle.ros.camera_info_topic")

    pose = None
    if options.tf_frames is None:
        if options.pose_topic is not None:
            pose = check(options.pose_topic, _POSE_TYPES, "pose_topic")
        else:
            poses = _of_types(topics, _POSE_TYPES)
            if not poses:
                tf = " (the bag has /tf: choose the frames with --tf-frames PARENT,CHILD or vehicle.ros.tf_frames)" \
                    if _of_types(topics, (TF,)) else ""
                raise InputError(f"{where}: no pose topic (nav_msgs/Odometry, geometry_msgs/PoseStamped){tf}; {present}")
            if len(poses) > 1:
                raise InputError(f"{where}: several pose topics ({', '.join(poses)}); choose one with "
                                 "--pose-topic or vehicle.ros.pose_topic")
            pose = poses[0]
    elif not _of_types(topics, (TF,)):
        raise InputError(f"{where}: tf_frames {list(options.tf_frames)} needs /tf or /tf_static, which the bag lacks; {present}")

    depth = None
    if options.depth_topic == "auto":
        depths = [t for t in _of_types(topics, (IMAGE,)) if _is_depth_name(t) and t != image]
        if len(depths) > 1:
            raise InputError(f"{where}: several depth topics ({', '.join(depths)}); choose one with --depth-topic "
                             "or vehicle.ros.depth_topic (null for none)")
        depth = depths[0] if depths else None
    elif options.depth_topic is not None:
        depth = check(options.depth_topic, (IMAGE,), "depth_topic")
    return Topics(image=image, camera_info=info, pose=pose, depth=depth)


# -- scanning --------------------------------------------------------------------------------------


def _header_stamp_ns(raw, is_ros2: bool) -> int:
    """The header stamp of a stamped message without deserializing its payload.

    ROS 2 CDR: a 4-byte encapsulation header (byte 1: 1 = little endian), then the Header's
    stamp (int32 sec, uint32 nanosec). ROS 1: uint32 seq, then the stamp (uint32 sec, nsec)."""
    data = bytes(raw[:12])
    if len(data) < 12:
        raise ValueError("message shorter than its header")
    if is_ros2:
        order = "<" if data[1] == 1 else ">"
        sec, nsec = struct.unpack(order + "iI", data[4:12])
    else:
        sec, nsec = struct.unpack("<II", data[4:12])
    return int(sec) * 1_000_000_000 + int(nsec)


class _TfTree:
    """Transforms of /tf (time series per edge) and /tf_static (constant), looked up parent -> child."""

    def __init__(self):
        self.parent_of: dict[str, str] = {}
        self.static: dict[str, np.ndarray] = {}  # child -> T_parent_child
        self.dynamic: dict[str, list[tuple[int, np.ndarray]]] = {}
        self._series: dict[str, tuple[np.ndarray, list[np.ndarray]]] = {}

    def add(self, parent: str, child: str, stamp_ns: int, T: np.ndarray, static: bool) -> None:
        parent, child = parent.lstrip("/"), child.lstrip("/")
        self.parent_of[child] = parent
        if static:
            self.static[child] = T
        else:
            self.dynamic.setdefault(child, []).append((stamp_ns, T))

    def finish(self) -> None:
        """Sort each edge's samples by stamp (the first of repeated stamps kept) for lookups."""
        self._series: dict[str, tuple[np.ndarray, list[np.ndarray]]] = {}
        for child, samples in self.dynamic.items():
            samples.sort(key=lambda s: s[0])
            stamps = np.array([s[0] for s in samples], dtype=np.int64)
            keep = np.concatenate([[True], np.diff(stamps) > 0])
            self._series[child] = (stamps[keep], [s[1] for s, k in zip(samples, keep) if k])

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self.parent_of and len(chain) < 64:
            chain.append(self.parent_of[chain[-1]])
        return chain

    def has_static_chain(self, parent: str, child: str) -> bool:
        return self.lookup(parent, child, None, 0.0) is not None

    def lookup(self, parent: str, child: str, t_ns: Optional[int], tolerance_s: float) -> Optional[np.ndarray]:
        """T_parent_child at ``t_ns`` (None: static edges only), or None when not connected / not in time."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        up_child, up_parent = self._chain(child), self._chain(parent)
        common = next((f for f in up_child if f in up_parent), None)
        if common is None:
            return None

        def to_ancestor(chain: list[str]) -> Optional[np.ndarray]:
            T = np.eye(4)
            for frame in chain[: chain.index(common)]:
                edge = self._edge(frame, t_ns, tolerance_s)
                if edge is None:
                    return None
                T = edge @ T
            return T

        T_common_child, T_common_parent = to_ancestor(up_child), to_ancestor(up_parent)
        if T_common_child is None or T_common_parent is None:
            return None
        return invert(T_common_parent) @ T_common_child

    def _edge(self, child: str, t_ns: Optional[int], tolerance_s: float) -> Optional[np.ndarray]:
        if child in self.static:
            return self.static[child]
        series = self._series.get(child)
        if series is None or t_ns is None:
            return None
        return _interpolate(series[0], series[1], t_ns, tolerance_s)


def _interpolate(stamps_ns: np.ndarray, poses: list[np.ndarray], t_ns: int, tolerance_s: float) -> Optional[np.ndarray]:
    """Pose at ``t_ns``: between the two samples around it when both lie within the tolerance
    (linear position, slerp rotation), else the nearest within it, else None."""
    from scipy.spatial.transform import Rotation, Slerp

    tol_ns = tolerance_s * 1e9
    i = int(np.searchsorted(stamps_ns, t_ns))
    if i < len(stamps_ns) and stamps_ns[i] == t_ns:
        return poses[i]
    if 0 < i < len(stamps_ns) and t_ns - stamps_ns[i - 1] <= tol_ns and stamps_ns[i] - t_ns <= tol_ns:
        a, b = poses[i - 1], poses[i]
        w = (t_ns - stamps_ns[i - 1]) / (stamps_ns[i] - stamps_ns[i - 1])
        R = Slerp([0.0, 1.0], Rotation.from_matrix([a[:3, :3], b[:3, :3]]))([w]).as_matrix()[0]
        return make_transform(R, (1 - w) * a[:3, 3] + w * b[:3, 3])
    candidates = [j for j in (i - 1, i) if 0 <= j < len(stamps_ns)]
    if not candidates:
        return None
    j = min(candidates, key=lambda k: abs(int(stamps_ns[k]) - t_ns))
    return poses[j] if abs(int(stamps_ns[j]) - t_ns) <= tol_ns else None


@dataclass
class _Scan:
    image_refs: list = field(default_factory=list)  # (stamp_ns, log_ns, ordinal)
    depth_refs: list = field(default_factory=list)
    camera_info: Any = None
    camera_frame: str = ""
    pose_stamps: list = field(default_factory=list)
    pose_matrices: list = field(default_factory=list)
    pose_parent: str = ""
    pose_child: str = ""
    tf: _TfTree = field(default_factory=_TfTree)
    first_image: Any = None


def _scan(reader, path: Path, topics: Topics, options: RosbagOptions, lenient: bool, skipped: list[str]) -> _Scan:
    """One pass over the selected topics: image and depth stamps (not their pixels), the first
    CameraInfo, every pose sample and transform."""
    scan = _Scan()
    wanted = {topics.image, topics.camera_info, topics.pose, topics.depth}
    tf_topics = {c.topic for c in reader.connections if c.msgtype == TF}
    connections = [c for c in reader.connections if c.topic in wanted or c.topic in tf_topics]
    is_ros2 = bool(reader.is2)
    last_log: dict[str, tuple[int, int]] = {}
    receive = options.stamps == "receive"
    count = 0
    try:
        for connection, log_ns, raw in reader.messages(connections):
            count += 1
            topic = connection.topic
            previous = last_log.get(topic)
            ordinal = previous[1] + 1 if previous is not None and previous[0] == log_ns else 0
            last_log[topic] = (log_ns, ordinal)
            where = f"{path}: {topic} message at {log_ns * 1e-9:.6f} s"
            try:
                if topic in (topics.image, topics.depth):
                    stamp = log_ns if receive else _header_stamp_ns(raw, is_ros2)
                    (scan.image_refs if topic == topics.image else scan.depth_refs).append((stamp, log_ns, ordinal))
                    if topic == topics.image and scan.first_image is None:
                        scan.first_image = (reader.deserialize(raw, connection.msgtype), connection.msgtype, where)
                    continue
                msg = reader.deserialize(raw, connection.msgtype)
                if topic == topics.camera_info:
                    if scan.camera_info is None:
                        scan.camera_info, scan.camera_frame = msg, msg.header.frame_id.lstrip("/")
                elif topic == topics.pose:
                    stamp = log_ns if receive else msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                    pose = msg.pose.pose if connection.msgtype in (ODOMETRY, POSE_COV_STAMPED) else msg.pose
                    T = ros_pose_to_matrix(pose)
                    if not np.all(np.isfinite(T)):
                        raise ValueError("NaN or inf in the pose")
                    scan.pose_stamps.append(stamp)
                    scan.pose_matrices.append(T)
                    if not scan.pose_parent:
                        scan.pose_parent = msg.header.frame_id.lstrip("/")
                        scan.pose_child = getattr(msg, "child_frame_id", "").lstrip("/")
                elif topic in tf_topics:
                    static = topic.rstrip("/").endswith("tf_static")
                    for t in msg.transforms:
                        stamp = log_ns if receive else t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
                        T = transform_from_ros(t.transform.translation, t.transform.rotation)
                        if not np.all(np.isfinite(T)):
                            raise ValueError(f"NaN or inf in the transform {t.header.frame_id} -> {t.child_frame_id}")
                        scan.tf.add(t.header.frame_id, t.child_frame_id, stamp, T, static)
            except InputError:
                raise
            except Exception as exc:
                skip_or_raise(f"{where}: malformed message ({_one_line(exc)})", lenient, skipped)
    except InputError:
        raise
    except Exception as exc:  # the storage itself (a cut or damaged file)
        raise InputError(f"{path}: cannot read the bag after {count} messages ({_one_line(exc)})") from None
    scan.tf.finish()
    return scan


def _in_time_order(refs: list, topic: str, path: Path, lenient: bool, skipped: list[str]) -> list:
    """Messages (in the order the bag holds them) whose stamps strictly increase."""
    kept = []
    for ref in refs:
        if kept and not ref[0] > kept[-1][0]:
            unstamped = "; the driver leaves header stamps at 0: use vehicle.ros.stamps: receive" if ref[0] == 0 else ""
            skip_or_raise(f"{path}: {topic}: message stamped {ref[0] * 1e-9:.6f} s comes after one stamped "
                          f"{kept[-1][0] * 1e-9:.6f} s (out of order or repeated); pass --lenient to drop such frames"
                          + unstamped, lenient, skipped)
            continue
        kept.append(ref)
    return kept


def _without_clock_jumps(refs: list, topic: str, path: Path, max_gap_s: float, lenient: bool, skipped: list[str]) -> list:
    """Frames without a gap over ``max_gap_s`` (a clock jump); lenient keeps the longest run."""
    if len(refs) < 2:
        return refs
    stamps = np.array([r[0] for r in refs], dtype=np.int64)
    gaps = np.nonzero(np.diff(stamps) > max_gap_s * 1e9)[0]
    if not len(gaps):
        return refs
    g = gaps[0]
    message = (f"{path}: {topic}: the clock jumps {(stamps[g + 1] - stamps[g]) * 1e-9:+.3f} s between frames "
               f"stamped {stamps[g] * 1e-9:.6f} s and {stamps[g + 1] * 1e-9:.6f} s (more than max_gap_s = {max_gap_s:g} s)")
    if not lenient:
        raise InputError(message + "; pass --lenient to keep the longest part, or raise vehicle.ros.max_gap_s")
    bounds = [0, *(gaps + 1), len(refs)]
    runs = [(bounds[k + 1] - bounds[k], bounds[k]) for k in range(len(bounds) - 1)]
    length, start = max(runs, key=lambda r: (r[0], -r[1]))
    skip_or_raise(message + f"; kept the longest part ({length} of {len(refs)} frames)", lenient, skipped)
    return refs[start:start + length]


def read_rosbag(
    path,
    lenient: bool = False,
    camera: Optional[CameraModel] = None,
    options: Optional[RosbagOptions] = None,
    T_body_camera: Optional[np.ndarray] = None,
    check_images: Optional[bool] = None,
) -> Recording:
    """Index a ROS bag into a :class:`Recording` whose frames load lazily from it.

    ``camera`` overrides the CameraInfo; ``T_body_camera`` is the mount used when /tf_static
    does not give it (default: a level forward camera). ``check_images`` (default: with
    ``lenient``) decodes every frame once so that lenient reading can drop undecodable ones.
    """
    path = Path(path)
    options = options if options is not None else RosbagOptions()
    if options.world not in ROS_WORLD_MODES:
        raise ValueError(f"world must be one of {ROS_WORLD_MODES}, got {options.world!r}")
    if not path.exists():
        raise InputError(f"{path}: bag not found")
    if not is_rosbag(path):
        raise InputError(f"{path}: not a ROS bag (expected a rosbag2 folder with metadata.yaml, or a "
                         f"{', '.join(ROSBAG_SUFFIXES)} file)")
    default_mount = T_BODY_CAMERA_FORWARD if T_body_camera is None else np.asarray(T_body_camera, dtype=np.float64)
    skipped: list[str] = []
    reader = _open_reader(path)
    try:
        topic_types = {c.topic: c.msgtype for c in reader.connections}
        topics = choose_topics(topic_types, options, str(path))
        scan = _scan(reader, path, topics, options, lenient, skipped)
    finally:
        reader.close()

    # Camera.
    if camera is None:
        if topics.camera_info is None or scan.camera_info is None:
            what = f"{topics.camera_info} holds no message" if topics.camera_info else "no sensor_msgs/CameraInfo topic"
            raise InputError(f"{path}: {what} for {topics.image}; record the camera's camera_info with it, "
                             "or give the calibration as an intrinsics.json (vehicle.intrinsics)")
        camera = camera_from_camera_info(scan.camera_info, f"{path}: {topics.camera_info}")
    if not scan.image_refs:
        raise InputError(f"{path}: {topics.image} holds no message")
    if scan.first_image is not None:
        image = decode_image(*scan.first_image)  # an unsupported encoding fails here, before playback
        if image.shape[:2] != camera.shape:
            raise InputError(f"{scan.first_image[2]}: image is {image.shape[1]}x{image.shape[0]}, its camera "
                             f"({topics.camera_info or 'intrinsics'}) is {camera.width}x{camera.height}")
    refs = _in_time_order(scan.image_refs, topics.image, path, lenient, skipped)
    refs = _without_clock_jumps(refs, topics.image, path, options.max_gap_s, lenient, skipped)
    depth_refs = []
    for ref in sorted(scan.depth_refs, key=lambda r: r[0]):  # association needs sorted stamps, each once
        if not depth_refs or ref[0] > depth_refs[-1][0]:
            depth_refs.append(ref)

    # Pose source: what the pose is of, and the camera mount.
    camera_frame = scan.camera_frame
    if options.tf_frames is not None:
        parent, child = (f.lstrip("/") for f in options.tf_frames)
        if child not in scan.tf.parent_of and parent not in scan.tf.parent_of:
            raise InputError(f"{path}: tf_frames {list(options.tf_frames)}: neither frame is in /tf or /tf_static "
                             f"(frames there: {', '.join(sorted(set(scan.tf.parent_of) | set(scan.tf.parent_of.values()))) or 'none'})")
        pose_source = f"TF {parent} -> {child}"
    else:
        if not scan.pose_stamps:
            raise InputError(f"{path}: {topics.pose} holds no usable pose message")
        order = np.argsort(np.asarray(scan.pose_stamps, dtype=np.int64), kind="stable")
        pose_stamps = np.asarray(scan.pose_stamps, dtype=np.int64)[order]
        pose_matrices = [scan.pose_matrices[k] for k in order]
        keep = np.concatenate([[True], np.diff(pose_stamps) > 0])  # a repeated stamp: the first sample
        pose_stamps = pose_stamps[keep]
        pose_matrices = [m for m, k in zip(pose_matrices, keep) if k]
        parent, child = scan.pose_parent, scan.pose_child or options.body_frame
        pose_source = f"{topics.pose} ({topic_types[topics.pose].replace('/msg/', '/')})"
    pose_is_camera = options.pose_frame == "camera" or (options.pose_frame == "auto" and bool(camera_frame) and child == camera_frame)
    if pose_is_camera:
        T_pose_camera, mount_source = np.eye(4), "the pose is the optical camera's"
    else:
        found = scan.tf.lookup(child, camera_frame, None, 0.0) if camera_frame else None
        if found is not None:
            T_pose_camera, mount_source = found, f"/tf_static {child} -> {camera_frame}"
        else:
            T_pose_camera, mount_source = default_mount, "default mount (no /tf_static chain " + \
                (f"{child} -> {camera_frame})" if camera_frame else "and no camera frame_id)")

    def pose_at(t_ns: int) -> Optional[np.ndarray]:
        if options.tf_frames is not None:
            return scan.tf.lookup(parent, child, t_ns, options.max_difference_s)
        return _interpolate(pose_stamps, pose_matrices, t_ns, options.max_difference_s)

    # Association.
    depth_of = {}
    if depth_refs:
        from .tum import associate_one_to_one

        depth_of = associate_one_to_one(np.array([r[0] for r in refs], dtype=np.float64),
                                        np.array([r[0] for r in depth_refs], dtype=np.float64),
                                        options.max_difference_s * 1e9)
    source = _BagSource(path)
    check = lenient if check_images is None else check_images
    frames: list[BagFrame] = []
    no_pose = no_depth = 0
    T_world_rosworld = None
    t0_ns = None
    for n, (stamp_ns, log_ns, ordinal) in enumerate(refs):
        T_rosworld_pose = pose_at(stamp_ns)
        if T_rosworld_pose is None:
            no_pose += 1
            continue
        T_rosworld_camera = T_rosworld_pose @ T_pose_camera
        if T_world_rosworld is None:
            T_rosworld_body0 = T_rosworld_camera @ invert(default_mount) if pose_is_camera else T_rosworld_pose
            T_world_rosworld = T_world_ros_world(T_rosworld_body0, options.world)
            t0_ns = stamp_ns
        k = depth_of.get(n)
        if topics.depth and k is None:
            no_depth += 1
        frame = BagFrame(
            index=len(frames),
            timestamp_s=(stamp_ns - t0_ns) * 1e-9,
            T_world_camera=T_world_rosworld @ T_rosworld_camera,
            image_path=path,
            depth_path=path if k is not None else None,
            depth_image_path=path if k is not None else None,
            source=source,
            image_topic=topics.image,
            image_key=(log_ns, ordinal),
            depth_topic=topics.depth,
            depth_key=(depth_refs[k][1], depth_refs[k][2]) if k is not None else None,
        )
        if check:
            try:
                frame.load_image()
            except InputError as exc:
                skip_or_raise(str(exc), lenient, skipped)
                continue
        frames.append(frame)
    plausible = check_pose_track(frames, lambda f: f"{path}: {pose_source}", lenient, skipped)
    if frames and not plausible:
        raise InputError(f"{path}: no camera frame with a plausible pose ({len(skipped)} skipped)")
    frames = plausible
    if not frames:
        span = lambda s: f"{min(s) * 1e-9:.3f}..{max(s) * 1e-9:.3f} s" if len(s) else "none"  # noqa: E731
        pose_span = span([r for r in pose_stamps]) if options.tf_frames is None else "TF"
        raise InputError(f"{path}: no camera frame has a pose within max_difference_s = {options.max_difference_s:g} s "
                         f"(frames {span([r[0] for r in refs])}, poses {pose_span}: different clocks? "
                         "try vehicle.ros.stamps: receive)")
    if no_depth == len(frames) and topics.depth:
        frames = [replace(f, depth_path=None, depth_image_path=None, depth_key=None) for f in frames]
    depth_camera = camera if any(f.has_depth for f in frames) else None  # registered: pixel for pixel the camera's
    info = {
        "time_origin_s": t0_ns * 1e-9,
        "topics": {"image": topics.image, "camera_info": topics.camera_info, "pose": topics.pose, "depth": topics.depth},
        "pose_source": pose_source,
        "camera_mount": mount_source,
        "T_body_camera": (default_mount if pose_is_camera else T_pose_camera).tolist(),
        "world": options.world,
        "stamps": options.stamps,
        "max_difference_s": options.max_difference_s,
        "dropped_no_pose": no_pose,
        "frames_without_depth": no_depth if topics.depth else None,
        "pose_is_ground_truth": options.pose_is_ground_truth,
    }
    return Recording(path=path, format="rosbag", camera=camera, frames=tuple(frames), depth_camera=depth_camera,
                     skipped=tuple(skipped), info=info)
