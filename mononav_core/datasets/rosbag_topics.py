"""Which topics of a bag are read: RosbagOptions and choose_topics (chosen ones checked, or detected)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

from ..errors import InputError
from .rosbag_messages import CAMERA_INFO, IMAGE, IMAGE_TYPES, POSE_TYPES, TF

__all__ = ["DEFAULT_MAX_DIFFERENCE_S", "DEFAULT_MAX_GAP_S", "RosbagOptions", "Topics", "choose_topics"]


DEFAULT_MAX_DIFFERENCE_S = 0.05
DEFAULT_MAX_GAP_S = 5.0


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


def _topics_line(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} ({m.replace('/msg/', '/')})" for t, m in sorted(topics.items())) or "none"


@dataclass(frozen=True)
class Topics:
    image: str
    camera_info: Optional[str]
    pose: Optional[str]
    depth: Optional[str]


def _of_types(topics: dict[str, str], types: Iterable[str]) -> list[str]:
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

    def check(topic: str, types: Iterable[str], key: str) -> str:
        if topic not in topics:
            raise InputError(f"{where}: {key} {topic!r} is not in the bag; {present}")
        if topics[topic] not in types:
            raise InputError(f"{where}: {key} {topic!r} is a {topics[topic]}, expected {' or '.join(types)}")
        return topic

    if options.image_topic is not None:
        image = check(options.image_topic, IMAGE_TYPES, "image_topic")
    else:
        cameras = [t for t in _of_types(topics, IMAGE_TYPES) if not _is_depth_name(t)]
        if not cameras:
            raise InputError(f"{where}: no camera topic (sensor_msgs/Image or CompressedImage); {present}")
        if len(cameras) > 1:
            raise InputError(f"{where}: several camera topics ({', '.join(cameras)}); choose one with "
                             f"--image-topic or vehicle.ros.image_topic")
        image = cameras[0]

    info: Optional[str]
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
            pose = check(options.pose_topic, POSE_TYPES, "pose_topic")
        else:
            poses = _of_types(topics, POSE_TYPES)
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
