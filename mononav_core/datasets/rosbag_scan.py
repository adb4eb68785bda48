"""One pass over a bag's selected topics (stamps, CameraInfo, poses, TF) and the camera stamp checks."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .recording import skip_or_raise
from .ros_frames import ros_pose_to_matrix, transform_from_ros
from .rosbag_messages import ODOMETRY, POSE_COV_STAMPED, TF
from .rosbag_storage import one_line
from .rosbag_tf import TfTree
from .rosbag_topics import RosbagOptions, Topics

__all__ = ["BagScan", "scan_bag", "in_time_order", "without_clock_jumps"]


def _header_stamp_ns(raw: bytes, is_ros2: bool) -> int:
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


@dataclass
class BagScan:
    image_refs: list[Any] = field(default_factory=list)  # (stamp_ns, log_ns, ordinal)
    depth_refs: list[Any] = field(default_factory=list)
    camera_info: Any = None
    camera_frame: str = ""
    pose_stamps: list[Any] = field(default_factory=list)
    pose_matrices: list[Any] = field(default_factory=list)
    pose_parent: str = ""
    pose_child: str = ""
    tf: TfTree = field(default_factory=TfTree)
    first_image: Any = None


def scan_bag(reader: Any, path: Path, topics: Topics, options: RosbagOptions, lenient: bool, skipped: list[str]) -> BagScan:
    """One pass over the selected topics: image and depth stamps (not their pixels), the first
    CameraInfo, every pose sample and transform."""
    scan = BagScan()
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
                skip_or_raise(f"{where}: malformed message ({one_line(exc)})", lenient, skipped)
    except InputError:
        raise
    except Exception as exc:  # the storage itself (a cut or damaged file)
        raise InputError(f"{path}: cannot read the bag after {count} messages ({one_line(exc)})") from None
    scan.tf.finish()
    return scan


def in_time_order(refs: list[Any], topic: str, path: Path, lenient: bool, skipped: list[str]) -> list[Any]:
    """Messages (in the order the bag holds them) whose stamps strictly increase."""
    kept: list[Any] = []
    for ref in refs:
        if kept and not ref[0] > kept[-1][0]:
            unstamped = "; the driver leaves header stamps at 0: use vehicle.ros.stamps: receive" if ref[0] == 0 else ""
            skip_or_raise(f"{path}: {topic}: message stamped {ref[0] * 1e-9:.6f} s comes after one stamped "
                          f"{kept[-1][0] * 1e-9:.6f} s (out of order or repeated); pass --lenient to drop such frames"
                          + unstamped, lenient, skipped)
            continue
        kept.append(ref)
    return kept


def without_clock_jumps(refs: list[Any], topic: str, path: Path, max_gap_s: float, lenient: bool, skipped: list[str]) -> list[Any]:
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
