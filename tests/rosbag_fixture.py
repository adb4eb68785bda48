"""ROS bags written with ``rosbags`` for the tests: a recording's frames, poses, camera and depth
as a drone driver would publish them (camera + camera_info, odometry / pose / TF, aligned depth).

``write_bag(recording, path, ...)`` writes rosbag2 (sqlite3 or MCAP) or a ROS 1 .bag. The body
pose published is ``T_world_camera @ inv(T_body_camera)`` of the REP 103 body (FLU) and
``/tf_static`` holds ``base_link -> camera_color_optical_frame`` = ``T_body_camera``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

import numpy as np

from mononav_core.camera import CameraModel
from mononav_core.datasets.mononav import depth_to_millimetres
from mononav_core.datasets.ros_frames import matrix_to_quaternion_xyzw
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import invert

CAMERA_FRAME = "camera_color_optical_frame"
IMAGE_TOPIC = "/camera/color/image_raw"
COMPRESSED_TOPIC = "/camera/color/image_raw/compressed"
INFO_TOPIC = "/camera/color/camera_info"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
ODOM_TOPIC = "/odom"
POSE_TOPIC = "/mavros/local_position/pose"


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class _Messages:
    """Builds messages of one ROS version's typestore."""

    def __init__(self, ros1: bool):
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self.store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.store.types:  # ROS 1's store lacks it: its one-line definition
            from rosbags.typesys import get_types_from_msg

            self.store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        self.t = self.store.types
        self.seq = 0

    def serialize(self, msg, msgtype: str):
        return self.store.serialize_ros1(msg, msgtype) if self.ros1 else self.store.serialize_cdr(msg, msgtype)

    def stamp(self, t_ns: int):
        return self.t["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)

    def header(self, t_ns: int, frame_id: str):
        H = self.t["std_msgs/msg/Header"]
        self.seq += 1
        if self.ros1:
            return H(seq=self.seq, stamp=self.stamp(t_ns), frame_id=frame_id)
        return H(stamp=self.stamp(t_ns), frame_id=frame_id)

    def image(self, t_ns: int, rgb: np.ndarray, encoding: str = "rgb8", frame_id: str = CAMERA_FRAME):
        data = rgb[..., ::-1] if encoding == "bgr8" else rgb
        data = np.ascontiguousarray(data, dtype=np.uint8)
        h, w = data.shape[:2]
        channels = 1 if data.ndim == 2 else data.shape[2]
        return self.t["sensor_msgs/msg/Image"](header=self.header(t_ns, frame_id), height=h, width=w, encoding=encoding,
                                               is_bigendian=0, step=w * channels, data=data.reshape(-1))

    def compressed(self, t_ns: int, data: bytes, fmt: str = "jpeg", frame_id: str = CAMERA_FRAME):
        return self.t["sensor_msgs/msg/CompressedImage"](header=self.header(t_ns, frame_id), format=fmt,
                                                         data=np.frombuffer(data, dtype=np.uint8))

    def depth_mm(self, t_ns: int, depth_m: np.ndarray, frame_id: str = CAMERA_FRAME):
        mm = depth_to_millimetres(depth_m)
        h, w = mm.shape
        return self.t["sensor_msgs/msg/Image"](header=self.header(t_ns, frame_id), height=h, width=w, encoding="16UC1",
                                               is_bigendian=0, step=2 * w, data=mm.view(np.uint8).reshape(-1))

    def camera_info(self, t_ns: int, camera: CameraModel, frame_id: str = CAMERA_FRAME):
        K = camera.K.reshape(-1)
        model = {"radtan": "plumb_bob", "fisheye": "equidistant"}.get(camera.model, "plumb_bob")
        D = np.asarray(getattr(camera, "distortion", np.zeros(5 if model == "plumb_bob" else 4)), dtype=np.float64)
        P = np.zeros(12)
        P[[0, 2, 5, 6, 10]] = K[[0, 2, 4, 5, 8]]
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        fields = dict(header=self.header(t_ns, frame_id), height=camera.height, width=camera.width, distortion_model=model,
                      binning_x=0, binning_y=0, roi=roi)
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        fields.update(dict(zip(names, (D, K.astype(np.float64), np.eye(3).reshape(-1), P))))
        return self.t["sensor_msgs/msg/CameraInfo"](**fields)

    def pose(self, T: np.ndarray):
        q = matrix_to_quaternion_xyzw(T[:3, :3])
        return self.t["geometry_msgs/msg/Pose"](
            position=self.t["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            orientation=self.t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))

    def odometry(self, t_ns: int, T_odom_body: np.ndarray, parent="odom", child="base_link"):
        cov = np.zeros(36)
        t = self.t
        twist = t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                             angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
        return t["nav_msgs/msg/Odometry"](
            header=self.header(t_ns, parent), child_frame_id=child,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(T_odom_body), covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov))

    def pose_stamped(self, t_ns: int, T: np.ndarray, parent="map"):
        return self.t["geometry_msgs/msg/PoseStamped"](header=self.header(t_ns, parent), pose=self.pose(T))

    def tf(self, t_ns: int, transforms: list[tuple[str, str, np.ndarray]]):
        t = self.t
        items = []
        for parent, child, T in transforms:
            q = matrix_to_quaternion_xyzw(T[:3, :3])
            items.append(t["geometry_msgs/msg/TransformStamped"](
                header=self.header(t_ns, parent), child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))))
        return t["tf2_msgs/msg/TFMessage"](transforms=items)


class BagWriter:
    """rosbag2 (storage 'sqlite3' or 'mcap') or ROS 1 ('ros1', a .bag file) writing by topic name."""

    def __init__(self, path: Path, storage: str = "sqlite3"):
        self.path, self.storage = Path(path), storage
        self.m = _Messages(ros1=(storage == "ros1"))
        if storage == "ros1":
            from rosbags.rosbag1 import Writer

            self.writer = Writer(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(self.path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.connections: dict[str, object] = {}

    def write(self, topic: str, msgtype: str, log_ns: int, msg=None, raw: Optional[bytes] = None) -> None:
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.m.store)
        data = raw if raw is not None else self.m.serialize(msg, msgtype)
        self.writer.write(self.connections[topic], log_ns, data)

    def close(self) -> None:
        self.writer.close()


def write_bag(
    recording,
    path: Path,
    storage: str = "sqlite3",
    image: str = "raw",
    pose: str = "odometry",
    depth: bool = True,
    camera_info: bool = True,
    static_tf: bool = True,
    T_body_camera: np.ndarray = T_BODY_CAMERA_FORWARD,
    T_odom_world: np.ndarray = np.eye(4),
    time_offset_s: float = 1_700_000_000.0,
    frame_hook: Optional[Callable] = None,
) -> Path:
    """A bag of ``recording`` (a :class:`Recording`): per frame the camera image (``raw``: rgb8
    pixels as decoded, ``compressed``: the JPEG file's own bytes), its pose (``odometry`` on
    /odom, ``pose`` PoseStamped on a MAVROS-style topic, ``tf`` odom -> base_link on /tf),
    aligned 16UC1 depth when the frame has it. ``T_odom_world`` places our world in the bag's;
    ``frame_hook(writer, n, frame, t_ns)`` may write more and returns False to skip the frame;
    ``image`` / ``pose`` "none" write no camera / pose topic (a hook may write its own)."""
    w = BagWriter(path, storage)
    m = w.m
    cam = recording.camera
    frames = list(recording.frames)
    T_camera_body = invert(T_body_camera)
    if static_tf:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", _ns(time_offset_s), m.tf(_ns(time_offset_s), [("base_link", CAMERA_FRAME, T_body_camera)]))
    for n, f in enumerate(frames):
        t_ns = _ns(time_offset_s) + _ns(f.timestamp_s)
        T_odom_body = T_odom_world @ f.T_world_camera @ T_camera_body
        if frame_hook is not None and frame_hook(w, n, f, t_ns) is False:
            continue
        if pose == "odometry":
            w.write(ODOM_TOPIC, "nav_msgs/msg/Odometry", t_ns, m.odometry(t_ns, T_odom_body))
        elif pose == "pose":
            w.write(POSE_TOPIC, "geometry_msgs/msg/PoseStamped", t_ns, m.pose_stamped(t_ns, T_odom_body, parent="odom"))
        elif pose == "tf":
            w.write("/tf", "tf2_msgs/msg/TFMessage", t_ns, m.tf(t_ns, [("odom", "base_link", T_odom_body)]))
        if camera_info:
            w.write(INFO_TOPIC, "sensor_msgs/msg/CameraInfo", t_ns, m.camera_info(t_ns, cam))
        if image == "raw":
            w.write(IMAGE_TOPIC, "sensor_msgs/msg/Image", t_ns, m.image(t_ns, f.load_image()))
        elif image == "compressed":
            w.write(COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage", t_ns, m.compressed(t_ns, Path(f.image_path).read_bytes()))
        if depth and f.has_depth:
            w.write(DEPTH_TOPIC, "sensor_msgs/msg/Image", t_ns, m.depth_mm(t_ns, f.load_depth()))
    w.close()
    return Path(path)
