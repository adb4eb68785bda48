"""Writing MCAP files with Foxglove's well-known schemas, ROS 2 encoded.

Foxglove publishes its schemas (RawImage, CompressedImage, CameraCalibration, FrameTransform,
PoseInFrame, PosesInFrame, PointCloud, ...) in several encodings; we write the ROS 2 one
(package ``foxglove_msgs``, schema encoding ``ros2msg``, messages CDR), so that one file opens
in Foxglove (which knows these schemas by name), in the ``mcap`` tools (with the ROS 2 decoder
of ``mcap-ros2-support``) and in ``rosbags`` (which reads MCAP storage with ros2msg schemas
only; a protobuf- or JSON-encoded channel is unreadable there). The message definitions below
are the published field lists (names and types as in Foxglove's schema reference and its
``foxglove_msgs`` ROS package; ROS 2 field names are lower case, so CameraCalibration's
``D K R P`` are ``d k r p``); a test checks the names against the published protobuf schemas
(``foxglove-schemas-protobuf``, in the test extra).

Serialisation is rosbags' CDR serializer over a typestore holding these definitions; ``mcap``
writes the file (zstd chunks, with a summary and chunk indexes, so readers seek).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, BinaryIO, Optional

import numpy as np

from .. import plyio
from ..errors import InputError

if TYPE_CHECKING:
    from ..camera import CameraModel

__all__ = ["FOXGLOVE_MSGS", "WORLD_FRAME", "McapWriter", "ns", "read_ply_points", "require_libraries"]

WORLD_FRAME = "world"

# ROS 2 definitions of the Foxglove schemas used here (dependencies first for registration).
FOXGLOVE_MSGS = {
    "foxglove_msgs/msg/PackedElementField": """
uint8 UNKNOWN=0
uint8 UINT8=1
uint8 INT8=2
uint8 UINT16=3
uint8 INT16=4
uint8 UINT32=5
uint8 INT32=6
uint8 FLOAT32=7
uint8 FLOAT64=8
string name
uint32 offset
uint8 type
""",
    "foxglove_msgs/msg/CompressedImage": """
builtin_interfaces/Time timestamp
string frame_id
uint8[] data
string format
""",
    "foxglove_msgs/msg/RawImage": """
builtin_interfaces/Time timestamp
string frame_id
uint32 width
uint32 height
string encoding
uint32 step
uint8[] data
""",
    "foxglove_msgs/msg/CameraCalibration": """
builtin_interfaces/Time timestamp
string frame_id
uint32 width
uint32 height
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
""",
    "foxglove_msgs/msg/FrameTransform": """
builtin_interfaces/Time timestamp
string parent_frame_id
string child_frame_id
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
""",
    "foxglove_msgs/msg/PoseInFrame": """
builtin_interfaces/Time timestamp
string frame_id
geometry_msgs/Pose pose
""",
    "foxglove_msgs/msg/PosesInFrame": """
builtin_interfaces/Time timestamp
string frame_id
geometry_msgs/Pose[] poses
""",
    "foxglove_msgs/msg/PointCloud": """
builtin_interfaces/Time timestamp
string frame_id
geometry_msgs/Pose pose
uint32 point_stride
foxglove_msgs/PackedElementField[] fields
uint8[] data
""",
}
_FLOAT32 = 7  # PackedElementField.FLOAT32


def ns(time_s: float) -> int:
    """Seconds -> integer nanoseconds (MCAP log times)."""
    return int(round(float(time_s) * 1e9))


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)  # builtin_interfaces and geometry_msgs
    types = {}
    for name, text in FOXGLOVE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def require_libraries() -> None:
    """InputError naming the extra when mcap or rosbags is missing (checked before work starts)."""
    try:
        import mcap.writer  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError:
        from ..errors import InputError

        raise InputError("writing MCAP needs the mcap and rosbags packages; install them with: "
                         "pip install 'mononav[rosbag]'") from None


class McapWriter:
    """Foxglove-schema messages into one MCAP file: ``write(topic, schema, time_s, **fields)``.

    Field helpers (``pose``, ``time``) build the nested ROS messages; ``close()`` finishes the
    file (summary, indexes). Import errors name the extra to install."""

    def __init__(self, stream: BinaryIO) -> None:
        require_libraries()
        from mcap.writer import Writer

        self.store = _typestore()
        self.types = self.store.types
        self._writer: Any = Writer(stream)
        self._writer.start(profile="ros2", library="mononav")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self.counts: dict[str, int] = {}

    # -- nested messages ---------------------------------------------------------------------
    def time(self, time_s: float) -> Any:
        t = ns(time_s)
        return self.types["builtin_interfaces/msg/Time"](sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)

    def pose(self, T: np.ndarray) -> Any:
        from .ros_frames import matrix_to_quaternion_xyzw

        q = matrix_to_quaternion_xyzw(T[:3, :3])
        return self.types["geometry_msgs/msg/Pose"](
            position=self.types["geometry_msgs/msg/Point"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
            orientation=self.types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))

    # -- messages ----------------------------------------------------------------------------
    def write(self, topic: str, schema: str, time_s: float, **fields: Any) -> None:
        """One message of ``foxglove_msgs/msg/<schema>`` on ``topic`` at ``time_s`` (log and header time)."""
        typename = f"foxglove_msgs/msg/{schema}"
        if topic not in self._channels:
            if typename not in self._schemas:
                msgdef, _ = self.store.generate_msgdef(typename, ros_version=2)
                self._schemas[typename] = self._writer.register_schema(name=typename, encoding="ros2msg",
                                                                       data=msgdef.encode("utf-8"))
            self._channels[topic] = (self._writer.register_channel(topic=topic, message_encoding="cdr",
                                                                   schema_id=self._schemas[typename]), typename)
        channel, registered = self._channels[topic]
        if registered != typename:
            raise ValueError(f"{topic}: registered as {registered}, written as {typename}")
        msg = self.types[typename](timestamp=self.time(time_s), **fields)
        data = bytes(self.store.serialize_cdr(msg, typename))
        t = ns(time_s)
        self._writer.add_message(channel_id=channel, log_time=t, publish_time=t, data=data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def compressed_image(self, topic: str, time_s: float, frame_id: str, jpeg_or_png: bytes, fmt: str) -> None:
        self.write(topic, "CompressedImage", time_s, frame_id=frame_id, data=np.frombuffer(jpeg_or_png, dtype=np.uint8), format=fmt)

    def depth_image(self, topic: str, time_s: float, frame_id: str, depth_m: np.ndarray) -> None:
        """HxW float32 metres as a 32FC1 RawImage (NaN kept: no depth)."""
        d = np.ascontiguousarray(depth_m, dtype="<f4")
        self.write(topic, "RawImage", time_s, frame_id=frame_id, width=d.shape[1], height=d.shape[0], encoding="32FC1",
                   step=4 * d.shape[1], data=d.view(np.uint8).reshape(-1))

    def calibration(self, topic: str, time_s: float, frame_id: str, camera: CameraModel) -> None:
        """A camera model as CameraCalibration (plumb_bob / kannala_brandt for OpenCV fisheye)."""
        model = getattr(camera, "model", "pinhole")
        distortion = [float(v) for v in getattr(camera, "distortion", np.zeros(5 if model != "fisheye" else 4))]
        name = "kannala_brandt" if model == "fisheye" else "plumb_bob"
        if model == "pinhole":
            distortion = [0.0] * 5
        K = camera.K
        P = np.zeros((3, 4))
        P[:3, :3] = K
        self.write(topic, "CameraCalibration", time_s, frame_id=frame_id, width=camera.width, height=camera.height,
                   distortion_model=name, d=np.asarray(distortion, dtype=np.float64), k=K.reshape(-1).astype(np.float64),
                   r=np.eye(3).reshape(-1), p=P.reshape(-1))

    def transform(self, topic: str, time_s: float, parent: str, child: str, T_parent_child: np.ndarray) -> None:
        from .ros_frames import matrix_to_quaternion_xyzw

        q = matrix_to_quaternion_xyzw(T_parent_child[:3, :3])
        t = T_parent_child[:3, 3]
        self.write(topic, "FrameTransform", time_s, parent_frame_id=parent, child_frame_id=child,
                   translation=self.types["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
                   rotation=self.types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))

    def pose_in_frame(self, topic: str, time_s: float, T_world_x: np.ndarray, frame_id: str = WORLD_FRAME) -> None:
        self.write(topic, "PoseInFrame", time_s, frame_id=frame_id, pose=self.pose(T_world_x))

    def path(self, topic: str, time_s: float, poses: list[Any], frame_id: str = WORLD_FRAME) -> None:
        self.write(topic, "PosesInFrame", time_s, frame_id=frame_id, poses=[self.pose(T) for T in poses])

    def point_cloud(self, topic: str, time_s: float, points_m: np.ndarray, frame_id: str = WORLD_FRAME) -> None:
        """(N, 3) points as a PointCloud of float32 x, y, z."""
        pts = np.ascontiguousarray(np.asarray(points_m, dtype="<f4").reshape(-1, 3))
        F = self.types["foxglove_msgs/msg/PackedElementField"]
        fields = [F(name=n, offset=4 * i, type=_FLOAT32) for i, n in enumerate("xyz")]
        self.write(topic, "PointCloud", time_s, frame_id=frame_id, pose=self.pose(np.eye(4)), point_stride=12,
                   fields=fields, data=pts.view(np.uint8).reshape(-1))

    def close(self) -> None:
        self._writer.finish()


def read_ply_points(path: str | os.PathLike[str]) -> Optional[np.ndarray]:
    """The x, y, z of a PLY vertex list (:func:`mononav_core.plyio.read_ply_points`), or None
    when unreadable: the map layer of an export is optional."""
    try:
        return plyio.read_ply_points(path)
    except InputError:
        return None
