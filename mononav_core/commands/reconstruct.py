"""``mononav reconstruct DATASET``: the original's estimate_depth + fuse_depth in one command.

The recording is played by the ``dataset`` vehicle and every frame goes through the same
:class:`mononav_core.pipeline.FramePipeline` as a live run (retarget -> depth -> integrate),
with the depth plugin, map backend and retargeting of a config. Outputs (in ``--output``,
default a new ``output.dir/<time>-reconstruct-<dataset name>`` folder, ``runs/`` by default:
the dataset is input and never written into): the map backend's file, its PLY exports,
``top_down.png`` with the camera path, ``reconstruct.json`` (figures) and ``config.yaml``, and
the derived ``kinect-rgb-images`` / ``kinect-depth-images`` folders (view and depth of the
un-rotated view) with the frames' images, poses and intrinsics, so the output folder is itself
a MonoNav dataset (``mononav replay OUTPUT --use-recorded-depth`` replays over the depth just
estimated).

``--use-recorded-depth`` fuses the recording's own depth (MonoNav kinect-depth-images or TUM
depth) instead of estimating it: it selects the internal ``recorded`` depth estimator, which
returns the ground-truth depth the pipeline puts into each view.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import shutil
import sys
from dataclasses import replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..errors import ConfigError, InputError, MonoNavError
from ..interfaces import GROUND_TRUTH, PLAYBACK, DepthEstimator, Params, PlaybackRequest
from ..progress import progress_enabled
from ..types import DepthImage, Setpoint, View

RECORDED_DEPTH = "recorded"
# Used when no --config is given: weight-free depth, the original's TSDF and planner, and the
# Kinect view camera the original retargeted to.
DEFAULT_CONFIG = {
    "depth": {"type": "multiview"},
    "map": {"type": "tsdf"},
    "planner": {"type": "primitives"},
    "retarget": {"camera": "kinect"},
}
_IGNORED_SETPOINT = Setpoint(0.0, 0.0, 0.0, 0.0, 0.0)  # a playback vehicle ignores commands
# What reconstruct writes into its output folder (an earlier run's are never merged with new
# ones; --overwrite removes exactly these, and only in a folder reconstruct wrote).
OUTPUT_NAMES = ("reconstruct.json", "top_down.png", "config.yaml", "kinect-rgb-images", "kinect-depth-images",
                "kinect-intrinsics.json", "crazyflie-rgb-images", "crazyflie-poses", "intrinsics.json",
                "crazyflie-timestamps.txt")
# The map backend's file and its exports: map, map.bt, map_occupied.ply, map_mesh.ply ... (not maps.txt)
MAP_OUTPUT = r"^map(_[a-z0-9]+)?(\.[a-z0-9]+)?$"
log = logging.getLogger(__name__)


class RecordedDepth(DepthEstimator):
    """The recording's own depth, as the pipeline put it into the view (``ground_truth_depth_m``)."""

    Params = Params
    requires = frozenset({GROUND_TRUTH})

    def estimate(self, view: View, history: Sequence[View] = ()) -> DepthImage:
        if view.ground_truth_depth_m is None:
            raise InputError(f"frame {view.frame_index}: the recording has no depth for this frame")
        return DepthImage(np.asarray(view.ground_truth_depth_m, dtype=np.float32), view.camera)


def registry_with_recorded_depth(registry=None):
    from ..plugins import PluginRegistry

    registry = registry if registry is not None else PluginRegistry()
    registry.register("depth", RECORDED_DEPTH, RecordedDepth, distribution="mononav (built in)")
    return registry


def find_player(registry, preferred: Optional[str] = None) -> str:
    """The vehicle plugin that plays recordings: ``preferred`` when given (it must provide
    ``playback``), else the one installed vehicle that provides it (imported to ask)."""
    from ..plugins import PluginRegistry  # noqa: F401  (type of registry)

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
    dataset,
    config_path: Optional[Path],
    overrides: Sequence[str],
    registry,
    request: Optional[PlaybackRequest] = None,
    use_recorded_depth: bool = False,
    base: Optional[dict] = None,
    source: str = "<defaults>",
    config_dir: Optional[Path] = None,
    player: Optional[str] = None,
):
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
    section = {k: v for k, v in old.items() if k != "type"} if old_type == player else {}
    section.update(registry.load("vehicles", player).playback_params(request))
    data["vehicle"] = {"type": player, **section}
    if use_recorded_depth:
        data["depth"] = {"type": RECORDED_DEPTH}
    try:
        data = apply_overrides(data, list(overrides or []))
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return resolve_config(data, registry, source=source, config_dir=config_dir)


def playback_request(args, use_recorded_depth: bool) -> PlaybackRequest:
    """The frame selection of the command-line options (the path is filled in later)."""
    fmt = getattr(args, "format", None) or "auto"
    return PlaybackRequest(path=Path("."), format=fmt, lenient=bool(getattr(args, "lenient", False)),
                           stride=getattr(args, "stride", None), max_frames=getattr(args, "max_frames", None),
                           recorded_depth=use_recorded_depth)


def check_writable(folder: Path, what: str = "--output") -> None:
    """Refuse folders without write permission bits, even for root (who bypasses them): a
    dataset shipped read-only (like shared/datasets) must stay untouched."""
    probe = Path(folder)
    while not probe.exists():
        probe = probe.parent
    if not (probe.stat().st_mode & 0o222) or not os.access(probe, os.W_OK):
        raise InputError(f"{folder}: cannot write there (read-only); choose another folder with {what}")


def output_names(folder: Path, names: Sequence[str] = OUTPUT_NAMES, pattern: Optional[str] = None) -> list[str]:
    """The outputs of a command present in ``folder``: ``names``, plus entries matching ``pattern``."""
    import re

    folder = Path(folder)
    found = [n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    if pattern is not None and folder.is_dir():
        found += sorted(p.name for p in folder.iterdir() if re.match(pattern, p.name) and p.name not in found)
    return found


def prepare_output(folder: Path, overwrite: bool = False, names: Sequence[str] = OUTPUT_NAMES,
                   what: str = "--output", command: str = "reconstruct", pattern: Optional[str] = MAP_OUTPUT,
                   inputs: Sequence = ()) -> None:
    """Make ``folder`` ready for a command's outputs, in one line when it cannot be: inside an
    input (inputs are read-only), a file in the way, no write permission, or an earlier run's
    outputs there (refused unless ``overwrite``, which removes them first so stale frames never
    mix with new ones: only ``names`` / ``pattern`` entries, and only in a folder the same
    command wrote, see :mod:`mononav_core.output_folders`). Writes the folder's manifest."""
    from ..output_folders import clear_previous_outputs, refuse_inside_inputs, write_manifest

    folder = Path(folder)
    refuse_inside_inputs(folder, inputs, what)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: {what} is a file, expected a folder")
    check_writable(folder, what)
    stale = output_names(folder, names, pattern) if folder.is_dir() else []
    if stale and not overwrite:
        raise InputError(f"{folder}: already holds outputs of an earlier run ({', '.join(stale)}); "
                         f"pass --overwrite to replace them or choose another {what}")
    if stale:
        clear_previous_outputs(folder, command, stale, report=f"{command}.json")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_manifest(folder, command)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create the {what} folder ({exc.strerror or exc})") from None


def identity_view_index(pipeline) -> Optional[int]:
    """The view whose pose is the frame's (the one the MonoNav kinect-* folders hold), if any."""
    for i, table in enumerate(pipeline.retargeter.tables):
        if np.allclose(table.T_camera_view, np.eye(4), atol=1e-12):
            return i
    return None


class OutputWriteError(MonoNavError):
    """An output file could not be written (disk full, quota, I/O error): one line, exit 1."""

    exit_code = 1


def reconstruct(config, output: Path, progress: bool = False, write_derived: bool = True, stream=None,
                overwrite: bool = False, inputs: Sequence = (), created: bool = False) -> dict:
    """Fuse every frame of the config's dataset vehicle; write the outputs; return the figures.

    ``inputs``: folders that must not be written into (the dataset; refused as ``output``).
    ``created``: the caller made ``output`` for this command (it is removed again on failure).
    A failure leaves none of this command's outputs behind; a failed write (full disk) is one
    line naming the file (:class:`OutputWriteError`)."""
    from ..output_folders import remove_own_outputs

    output = Path(output)
    prepare_output(output, overwrite=overwrite, inputs=inputs)
    try:
        return _reconstruct(config, output, progress, write_derived, stream)
    except BaseException as exc:
        remove_own_outputs(output, output_names(output), created)
        if isinstance(exc, OSError):
            raise OutputWriteError(_write_error_line(output, exc)) from None
        raise


def _write_error_line(output: Path, exc: OSError) -> str:
    name = exc.filename if exc.filename else output
    why = exc.strerror
    if not why:  # an OSError made from a message (a video encoder's broken pipe): the disk may say why
        try:
            st = os.statvfs(output)
            why = "No space left on device" if st.f_bavail * st.f_frsize < 1024 * 1024 else None
        except OSError:
            pass
    return f"{name}: cannot write the output ({why or type(exc).__name__}); nothing was kept in {output}"


def _reconstruct(config, output: Path, progress: bool, write_derived: bool, stream) -> dict:
    from ..atomic import write_text_atomic, write_with_atomic
    from ..datasets.mononav import MonoNavWriter
    from ..loop import StageTimer, build_components
    from ..pipeline import FramePipeline

    components = build_components(config, output)
    try:
        vehicle = components.vehicle
        recording = vehicle.playback_recording()
        if recording is None:
            raise ConfigError(f"{config.source}: vehicle {components.names['vehicle']!r} plays no recording "
                              f"(reconstruct needs a vehicle that provides {PLAYBACK!r})")
        if components.names["depth"] == RECORDED_DEPTH and GROUND_TRUTH not in vehicle.provides:
            raise InputError(
                f"{recording.path}: --use-recorded-depth needs depth in the camera of the "
                "played images (TUM depth, or MonoNav kinect-depth-images with vehicle.images=kinect)"
            )
        try:
            pipeline = FramePipeline(vehicle.camera, components.depth, components.map, config.retarget, names=components.names)
        except ConfigError as exc:  # views that see nothing of the camera: name the config file
            raise ConfigError(f"{config.source}: {exc}") from None
        derived_view = identity_view_index(pipeline) if write_derived else None
        writer = MonoNavWriter(output) if derived_view is not None else None
        if write_derived and derived_view is None:
            log.warning("no un-rotated view (retarget.views_yaw_deg has no 0 at pitch 0): kinect-* folders not written")
        if writer is not None:
            writer.write_intrinsics(vehicle.camera)
        timer = StageTimer()
        positions, valid_fractions, frame_indices = [], [], []
        total = len(recording)
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", desc="reconstruct", disable=not progress, file=stream or sys.stderr)
        vehicle.start()
        while not vehicle.finished():
            observation = vehicle.observe()
            record = pipeline.process(observation)
            if record is not None:
                frame = observation.frame
                timer.add(record.timings_ms)
                positions.append(frame.T_world_camera[:3, 3].copy())
                frame_indices.append(frame.index)
                valid_fractions.append(float(np.mean([d.valid.mean() for d in record.depths])))
                if writer is not None:
                    # The output is a MonoNav dataset of its own: the frame (image, pose, time)
                    # beside its retargeted view and estimated depth.
                    writer.write_frame(frame.index, frame.image, frame.T_world_camera, timestamp_s=frame.timestamp_s)
                    view, depth = record.views[derived_view], record.depths[derived_view]
                    writer.write_kinect(frame.index, view.image, depth.depth_m, camera=view.camera)
                bar.update(1)
            vehicle.apply(_IGNORED_SETPOINT)
        bar.close()
        path = np.array(positions).reshape(-1, 3)
        map_ = components.map
        artifacts = {"map": str(map_.save(output / "map")), "ply": [str(p) for p in map_.export_ply(output, "map")]}
        from ..plotting import plot_top_down

        occupied = map_.occupied_points()
        write_with_atomic(output / "top_down.png", lambda tmp: plot_top_down(
            tmp, occupied, {"camera path": path}, path[0] if len(path) else None, None,
            title=f"{Path(recording.path).name}: {len(path)} frames, "
                  f"{components.names['depth']} depth, {components.names['map']} map"))
        artifacts["top_down"] = str(output / "top_down.png")
        if writer is not None:
            artifacts["derived"] = [str(output / "kinect-rgb-images"), str(output / "kinect-depth-images")]
        write_text_atomic(output / "config.yaml", config.to_yaml())
        summary = {
            "dataset": str(recording.path),
            "format": recording.format,
            "frames": len(path),
            "frame_indices": [int(i) for i in frame_indices],
            "skipped": list(recording.skipped),
            "plugins": dict(components.names),
            "view_camera": pipeline.view_camera.to_dict(),
            "views_per_frame": len(pipeline.retargeter.tables),
            "valid_depth_fraction_mean": round(float(np.mean(valid_fractions)), 4) if valid_fractions else None,
            "path_length_m": round(float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))), 4) if len(path) > 1 else 0.0,
            "occupied_points": int(len(occupied)),
            "map": map_.stats(),
            "timings_ms": timer.means(),
            "field_of_view": pipeline.retargeter.field_of_view_report(),
            "artifacts": artifacts,
        }
        # Written last: a folder with reconstruct.json holds complete outputs.
        write_text_atomic(output / "reconstruct.json", json.dumps(summary, indent=2, default=_json_default))
        return summary
    finally:
        components.close()


def _json_default(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def add_dataset_arguments(p) -> None:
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


def ros_overrides(args) -> list[str]:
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


def default_output(config, command: str, source: Path, inputs: Sequence) -> Path:
    """A new folder ``output.dir/<time>-<command>-<source name>`` for a command's outputs
    (``runs/`` by default); never inside one of ``inputs`` (then ``./runs``; one line when that
    is inside an input too)."""
    from ..output_folders import default_output_folder

    name = Path(source).resolve().name.split(".")[0] or "dataset"
    return default_output_folder(config.output.dir, command, name, inputs)


def check_dataset_folder(dataset: Path, what: str = "dataset") -> None:
    """One line when the recording folder is missing or cannot be read."""
    from ..datasets.rosbag import is_rosbag

    if is_rosbag(dataset):
        return  # a bag file (or rosbag2 folder): the reader says what is wrong with it
    if not dataset.exists():
        raise InputError(f"{dataset}: {what} folder not found")
    if not dataset.is_dir():
        raise InputError(f"{dataset}: {what} is a file, expected a recording folder")
    try:
        next(iter(os.scandir(dataset)), None)
    except OSError as exc:
        raise InputError(f"{dataset}: cannot read the {what} folder ({exc.strerror or exc})") from None


def run_reconstruct(args) -> int:
    from ..cli import plugin_registry

    dataset = Path(args.dataset)
    check_dataset_folder(dataset)
    if (dataset / "recording").is_dir() and (dataset / "config.yaml").is_file():
        dataset = dataset / "recording"  # a run folder: its recorded frames
    if args.stride is not None and args.stride < 1:
        raise InputError(f"--stride: expected a positive integer, got {args.stride}")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames: expected a positive integer, got {args.max_frames}")
    registry = registry_with_recorded_depth(plugin_registry(args))
    request = playback_request(args, args.use_recorded_depth)
    config = recording_config(dataset, args.config, list(args.overrides) + ros_overrides(args), registry, request,
                              args.use_recorded_depth, player=args.player)
    inputs = [Path(args.dataset), dataset]
    output, created = (Path(args.output), False) if args.output else (default_output(config, "reconstruct", args.dataset, inputs), True)
    progress = progress_enabled(config.output.progress)
    try:
        summary = reconstruct(config, output, progress=progress, write_derived=not args.no_derived,
                              overwrite=args.overwrite, inputs=inputs, created=created)
    except BaseException:
        if created:
            from ..output_folders import remove_own_outputs

            remove_own_outputs(output, (), created)  # refused before it began: no empty folder left
        raise
    print(
        f"frames={summary['frames']} depth={summary['plugins']['depth']} map={summary['plugins']['map']} "
        f"valid_depth={summary['valid_depth_fraction_mean']} occupied_points={summary['occupied_points']} "
        f"path_length_m={summary['path_length_m']}"
    )
    print(f"outputs: {output}")
    return 0


def add_command(subparsers) -> None:
    p = subparsers.add_parser(
        "reconstruct",
        help="estimate depth and fuse a recorded dataset into a map (MonoNav or TUM RGB-D layout)",
        description="Retarget, estimate depth and fuse every frame of a recording; write the map, PLY, a top-down PNG and the kinect-* folders.",
    )
    p.add_argument("dataset", help="recording folder (MonoNav layout, a run's recording/ folder, or TUM RGB-D) or ROS bag (rosbag2 folder, .bag, .mcap, .db3)")
    add_dataset_arguments(p)
    p.add_argument("--output", type=Path, help="output folder (default: a new output.dir/<time>-reconstruct-<name>, "
                   "runs/ unless the config says otherwise; never inside the dataset)")
    p.add_argument("--use-recorded-depth", action="store_true", help="fuse the recording's own depth instead of estimating it")
    p.add_argument("--no-derived", action="store_true", help="do not write the kinect-rgb-images / kinect-depth-images folders")
    p.set_defaults(func=run_reconstruct)
