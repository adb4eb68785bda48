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

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, TextIO

import numpy as np

from ..episode.provenance import provenance
from ..errors import ConfigError, InputError
from ..interfaces import GROUND_TRUTH, PLAYBACK
from ..progress import progress_enabled
from ..types import Setpoint
# The recording's config and the output folder live in their own modules (issue 25 item 1); their
# names stay importable from here, as other code and plugins have always imported them.
from .command_outputs import (  # noqa: F401
    MAP_OUTPUT, OUTPUT_NAMES, Inputs, OutputWriteError, _write_error_line, check_dataset_folder, check_writable,
    default_output, output_names, prepare_output,
)
from .playback_config import (  # noqa: F401
    DEFAULT_CONFIG, RECORDED_DEPTH, RecordedDepth, add_dataset_arguments, find_player, playback_request,
    recording_config, registry_with_recorded_depth, ros_overrides,
)

if TYPE_CHECKING:
    from ..cli import CommandSet
    from ..config import RunConfig
    from ..pipeline import FramePipeline

_IGNORED_SETPOINT = Setpoint(0.0, 0.0, 0.0, 0.0, 0.0)  # a playback vehicle ignores commands
log = logging.getLogger(__name__)


def identity_view_index(pipeline: FramePipeline) -> Optional[int]:
    """The view whose pose is the frame's (the one the MonoNav kinect-* folders hold), if any."""
    for i, table in enumerate(pipeline.retargeter.tables):
        if np.allclose(table.T_camera_view, np.eye(4), atol=1e-12):
            return i
    return None


def reconstruct(config: RunConfig, output: Path, progress: bool = False, write_derived: bool = True,
                stream: Optional[TextIO] = None, overwrite: bool = False, inputs: Inputs = (),
                created: bool = False) -> dict[str, Any]:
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


def _reconstruct(config: RunConfig, output: Path, progress: bool, write_derived: bool,
                 stream: Optional[TextIO]) -> dict[str, Any]:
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
        positions: list[np.ndarray] = []
        valid_fractions: list[float] = []
        frame_indices: list[int] = []
        total = len(recording)
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", desc="reconstruct", disable=not progress, file=stream or sys.stderr)
        vehicle.start()
        while not vehicle.finished():
            observation = vehicle.observe()
            record = pipeline.process(observation)
            if record is not None:
                frame = observation.frame
                assert frame is not None  # a processed observation has its frame
                timer.add(record.timings_ms)
                positions.append(frame.T_world_camera[:3, 3].copy())
                frame_indices.append(frame.index)
                valid_fractions.append(float(np.mean([d.valid.mean() for d in record.depths])))
                if writer is not None and derived_view is not None:  # (both or neither)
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
            "provenance": provenance(config),  # version, commit, date, command line, config.yaml's hash
        }
        # Written last: a folder with reconstruct.json holds complete outputs.
        write_text_atomic(output / "reconstruct.json", json.dumps(summary, indent=2, default=_json_default))
        return summary
    finally:
        components.close()


def _json_default(value: object) -> object:
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def run_reconstruct(args: argparse.Namespace) -> int:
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


def add_command(subparsers: CommandSet) -> None:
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
