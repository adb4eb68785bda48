"""The config of a command that plays a recording (``reconstruct``, ``replay``): the playback
vehicle that plays it, the ``recorded`` depth estimator (``--use-recorded-depth``), the frame
selection and ROS bag options of the command line.
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np

from ..errors import ConfigError, InputError, MonoNavError
from ..interfaces import GROUND_TRUTH, PLAYBACK, DepthEstimator, Params, PlaybackRequest
from ..types import DepthImage, View

if TYPE_CHECKING:  # imported where used (the registry finds the installed plugins)
    from ..config import RunConfig
    from ..plugins import PluginRegistry

log = logging.getLogger("mononav_core.commands.reconstruct")  # the name its warnings always had

RECORDED_DEPTH = "recorded"


# Used when no --config is given: weight-free depth, the original's TSDF and planner, and the
# Kinect view camera the original retargeted to.
DEFAULT_CONFIG = {
    "depth": {"type": "multiview"},
    "map": {"type": "tsdf"},
    "planner": {"type": "primitives"},
    "retarget": {"camera": "kinect"},
}


class RecordedDepth(DepthEstimator[Params]):
    """The recording's own depth, as the pipeline put it into the view (``ground_truth_depth_m``)."""

    Params = Params
    requires = frozenset({GROUND_TRUTH})

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        if view.ground_truth_depth_m is None:
            raise InputError(f"frame {view.frame_index}: the recording has no depth for this frame")
        return DepthImage(np.asarray(view.ground_truth_depth_m, dtype=np.float32), view.camera)


def registry_with_recorded_depth(registry: Optional[PluginRegistry] = None) -> PluginRegistry:
    from ..plugins import PluginRegistry

    registry = registry if registry is not None else PluginRegistry()
    registry.register("depth", RECORDED_DEPTH, RecordedDepth, distribution="mononav (built in)")
    return registry


def find_player(registry: PluginRegistry, preferred: Optional[str] = None) -> str:
    """The vehicle plugin that plays recordings: ``preferred`` when given (it must provide
    ``playback``), else the one installed vehicle that provides it (imported to ask)."""
    def plays(name: str) -> bool:
        return PLAYBACK in getattr(registry.load("vehicles", name), "provides", frozenset())

    if preferred is not None:
        if not plays(preferred):
            raise ConfigError(f"vehicle {preferred!r} does not play recordings (it does not provide {PLAYBACK!r})")
        return preferred
    players, broken = [], []
    for name in registry.names("vehicles"):
        try:
            if plays(name):
                players.append(name)
        except MonoNavError as exc:  # a broken robot plugin must not block offline work: say so
            broken.append(name)
            log.warning("%s (skipped while looking for a playback vehicle)", exc)
    if not players:
        extra = f"; broken: {', '.join(broken)}" if broken else ""
        raise ConfigError(f"no installed vehicle plugin provides {PLAYBACK!r} (installed: "
                          f"{', '.join(registry.names('vehicles')) or 'none'}{extra}); install mononav-vehicles")
    if len(players) > 1:
        raise ConfigError(f"several vehicle plugins play recordings ({', '.join(players)}); choose one with --player NAME")
    return players[0]


def recording_config(
    dataset: str | os.PathLike[str],
    config_path: Optional[Path],
    overrides: Sequence[str],
    registry: PluginRegistry,
    request: Optional[PlaybackRequest] = None,
    use_recorded_depth: bool = False,
    base: Optional[dict[str, Any]] = None,
    source: str = "<defaults>",
    config_dir: Optional[Path] = None,
    player: Optional[str] = None,
) -> RunConfig:
    """A validated config whose vehicle plays ``dataset``.

    The config comes from ``config_path``, else ``base``, else :data:`DEFAULT_CONFIG`; its
    vehicle section is replaced by a playback vehicle's (keeping its keys if it already was
    one: ``player``, else the config's vehicle when it plays recordings, else the installed
    one that does), then ``--set`` overrides apply (so ``vehicle.stride=2`` works).
    """
    from ..config import apply_overrides, load_yaml, resolve_config

    if config_path is not None:
        data = load_yaml(config_path)
        source, config_dir = str(config_path), Path(config_path).resolve().parent
    else:
        data = copy.deepcopy(base if base is not None else DEFAULT_CONFIG)
        config_dir = Path(config_dir) if config_dir is not None else Path.cwd()
    request = request if request is not None else PlaybackRequest(Path(dataset))
    request = replace(request, path=Path(dataset), recorded_depth=use_recorded_depth or request.recorded_depth)
    old = data.get("vehicle")
    old_type = old.get("type") if isinstance(old, dict) else None
    if player is None and isinstance(old_type, str) and old_type in registry.names("vehicles"):
        try:
            if PLAYBACK in getattr(registry.load("vehicles", old_type), "provides", frozenset()):
                player = old_type
        except MonoNavError:
            pass  # the config's (live) vehicle is broken here: it is replaced anyway
    player = find_player(registry, player)
    section = {k: v for k, v in old.items() if k != "type"} if isinstance(old, dict) and old_type == player else {}
    section.update(registry.load("vehicles", player).playback_params(request))
    data["vehicle"] = {"type": player, **section}
    if use_recorded_depth:
        data["depth"] = {"type": RECORDED_DEPTH}
    try:
        data = apply_overrides(data, list(overrides or []))
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return resolve_config(data, registry, source=source, config_dir=config_dir)


def playback_request(args: argparse.Namespace, use_recorded_depth: bool) -> PlaybackRequest:
    """The frame selection of the command-line options (the path is filled in later)."""
    fmt = getattr(args, "format", None) or "auto"
    return PlaybackRequest(path=Path("."), format=fmt, lenient=bool(getattr(args, "lenient", False)),
                           stride=getattr(args, "stride", None), max_frames=getattr(args, "max_frames", None),
                           recorded_depth=use_recorded_depth)


def add_dataset_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, help="YAML config (depth, map, planner, retarget); its vehicle is replaced by the dataset")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. map.voxel_size_m=0.05 or vehicle.stride=2 (repeatable)")
    p.add_argument("--format", choices=["auto", "mononav", "tum", "rosbag"], default="auto", help="dataset layout (default: detect)")
    ros = p.add_argument_group("ROS bags (default: detected; same as --set vehicle.ros.KEY=VALUE)")
    for key, what in (("image", "camera topic (sensor_msgs/Image or CompressedImage)"), ("camera-info", "its sensor_msgs/CameraInfo"),
                      ("pose", "nav_msgs/Odometry or geometry_msgs/PoseStamped topic"), ("depth", "depth topic registered to the camera ('none': no depth)")):
        ros.add_argument(f"--{key}-topic", metavar="TOPIC", help=what)
    ros.add_argument("--tf-frames", metavar="PARENT,CHILD", help="take the pose from TF between two frames, e.g. odom,base_link")
    p.add_argument("--lenient", action="store_true", help="skip frames with missing or malformed files (with a warning)")
    p.add_argument("--stride", type=int, help="use every N-th frame")
    p.add_argument("--max-frames", type=int, help="use at most this many frames (from the start)")
    p.add_argument("--player", metavar="VEHICLE", help="the vehicle plugin that plays the recording "
                   "(default: the installed one that provides 'playback')")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs of an earlier run in the output folder")


def ros_overrides(args: argparse.Namespace) -> list[str]:
    """The ROS bag options of the command line as ``vehicle.ros.*`` overrides."""
    out = []
    for key in ("image", "camera_info", "pose", "depth"):
        topic = getattr(args, f"{key}_topic", None)
        if topic is not None:
            value = "null" if key == "depth" and topic.lower() == "none" else json.dumps(topic)
            out.append(f"vehicle.ros.{key}_topic={value}")
    frames = getattr(args, "tf_frames", None)
    if frames is not None:
        parts = [f.strip() for f in frames.split(",")]
        if len(parts) != 2 or not all(parts):
            raise InputError(f"--tf-frames: expected PARENT,CHILD (e.g. odom,base_link), got {frames!r}")
        out.append(f"vehicle.ros.tf_frames={json.dumps(parts)}")
    return out
