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

The code lives in one module per concept: ``rosbag_messages`` (message types, decoding,
CameraInfo), ``rosbag_topics`` (options, choosing topics), ``rosbag_storage`` (opening a bag,
lazily loaded frames), ``rosbag_tf`` (TF tree, pose interpolation), ``rosbag_scan`` (the pass
over the bag); :func:`read_rosbag` here puts them together.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ..camera import CameraModel
from ..errors import InputError
from ..frames import T_BODY_CAMERA_FORWARD
from ..geometry import invert
from .recording import Recording, check_pose_track, skip_or_raise
from .ros_frames import ROS_WORLD_MODES, T_world_ros_world
from .rosbag_messages import (CAMERA_INFO, COMPRESSED_IMAGE, IMAGE, ODOMETRY, POSE_COV_STAMPED, POSE_STAMPED, TF,
                              camera_from_camera_info, decode_depth, decode_image)
from .rosbag_scan import in_time_order, scan_bag, without_clock_jumps
from .rosbag_storage import ROSBAG_SUFFIXES, BagFrame, BagSource, is_rosbag, list_topics, open_reader
from .rosbag_tf import interpolate_pose
from .rosbag_topics import DEFAULT_MAX_DIFFERENCE_S, DEFAULT_MAX_GAP_S, RosbagOptions, choose_topics
from .rosbag_topics import Topics  # noqa: F401 - defined here before the split

__all__ = ["ROSBAG_SUFFIXES", "DEFAULT_MAX_DIFFERENCE_S", "DEFAULT_MAX_GAP_S", "IMAGE", "COMPRESSED_IMAGE",
           "CAMERA_INFO", "ODOMETRY", "POSE_STAMPED", "POSE_COV_STAMPED", "TF", "RosbagOptions", "is_rosbag",
           "camera_from_camera_info", "choose_topics", "decode_image", "decode_depth", "read_rosbag",
           "BagFrame", "list_topics"]


def read_rosbag(
    path: str | os.PathLike[str],
    lenient: bool = False,
    camera: Optional[CameraModel] = None,
    options: Optional[RosbagOptions] = None,
    T_body_camera: Optional[np.ndarray] = None,
    check_images: Optional[bool] = None,
    pose_track: bool = True,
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
    reader = open_reader(path)
    try:
        topic_types = {c.topic: c.msgtype for c in reader.connections}
        topics = choose_topics(topic_types, options, str(path))
        scan = scan_bag(reader, path, topics, options, lenient, skipped)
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
    refs = in_time_order(scan.image_refs, topics.image, path, lenient, skipped)
    refs = without_clock_jumps(refs, topics.image, path, options.max_gap_s, lenient, skipped)
    depth_refs: list[Any] = []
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
        return interpolate_pose(pose_stamps, pose_matrices, t_ns, options.max_difference_s)

    # Association.
    depth_of = {}
    if depth_refs:
        from .tum import associate_one_to_one

        depth_of = associate_one_to_one(np.array([r[0] for r in refs], dtype=np.float64),
                                        np.array([r[0] for r in depth_refs], dtype=np.float64),
                                        options.max_difference_s * 1e9)
    source = BagSource(path)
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
    plausible = check_pose_track(frames, lambda f: f"{path}: {pose_source}", lenient, skipped, track=pose_track)
    if frames and not plausible:
        raise InputError(f"{path}: no camera frame with a plausible pose ({len(skipped)} skipped)")
    frames = plausible
    if not frames:
        span: Callable[[list[int]], str] = lambda s: f"{min(s) * 1e-9:.3f}..{max(s) * 1e-9:.3f} s" if len(s) else "none"  # noqa: E731
        pose_span = span([r for r in pose_stamps]) if options.tf_frames is None else "TF"
        raise InputError(f"{path}: no camera frame has a pose within max_difference_s = {options.max_difference_s:g} s "
                         f"(frames {span([r[0] for r in refs])}, poses {pose_span}: different clocks? "
                         "try vehicle.ros.stamps: receive)")
    if no_depth == len(frames) and topics.depth:
        frames = [replace(f, depth_path=None, depth_image_path=None, depth_key=None) for f in frames]
    depth_camera = camera if any(f.has_depth for f in frames) else None  # registered: pixel for pixel the camera's
    assert t0_ns is not None  # set with the first frame, and there is one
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
