"""``mononav export RUN --format mcap``: a run folder as one MCAP file for Foxglove (and rosbags).

Streams (Foxglove schemas, ROS 2 encoded: see :mod:`mononav_core.datasets.foxglove_mcap`):

| topic | schema | from the run folder |
|---|---|---|
| ``/camera/image``, ``/camera/calibration`` | CompressedImage (the recorded JPEG, not re-encoded), CameraCalibration | ``recording/`` frames and ``intrinsics.json`` |
| ``/view/image``, ``/view/depth``, ``/view/calibration`` | CompressedImage, RawImage (32FC1 metres), CameraCalibration | ``recording/kinect-*`` (runs with ``output.record_views``) |
| ``/tf`` | FrameTransform: world -> camera (each frame), world -> body and world -> body_true (each step), camera -> view | recording poses, ``steps.csv`` |
| ``/pose/estimated``, ``/pose/true`` | PoseInFrame | ``steps.csv`` (estimated and true pose) |
| ``/path/flown``, ``/path/true`` | PosesInFrame, the path so far, once a second and at the end | ``steps.csv`` |
| ``/goal`` | PoseInFrame | ``summary.json`` |
| ``/map`` | PointCloud (float32 x y z) at the end | ``map_occupied.ply`` |
| ``/plan/path`` | PosesInFrame at each plan | only with ``--fly`` (a run folder does not keep plans) |

Times are the vehicle clock of the run (seconds from its start, written as nanoseconds since
the epoch 0); frames are in our conventions (world z up, camera optical RDF; docs/conventions.md).

``mononav export CONFIG --fly`` flies the config (a normal ``mononav run``, run folder and all)
with an in-process hook that keeps each plan's path and a snapshot of the map every
``--map-period-s`` seconds, then exports at run end: the MCAP then also holds ``/plan/path`` and
a growing ``/map``. The run folder is never changed by an export (``--output`` defaults to
``<RUN>.mcap`` beside it).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from ..errors import InputError
from ..hooks import hookimpl

if TYPE_CHECKING:
    from ..types import Plan, Stop, VehicleState
    from ..cli import CommandSet
    from ..loop import Run

__all__ = ["export_run_mcap", "PlanRecorder", "add_command"]

PATH_PERIOD_S = 1.0  # how often the growing flown path is published


def _is_run_folder(folder: Path) -> bool:
    return folder.is_dir() and (folder / "config.yaml").is_file() and (
        (folder / "steps.csv").is_file() or (folder / "recording").is_dir())


def _read_steps(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read the step log ({exc})") from None
    out = []
    for n, row in enumerate(rows, start=2):
        try:
            step: dict[str, Any] = {"time_s": float(row["time_s"]),
                    "pose": tuple(float(row[k]) for k in ("x_m", "y_m", "z_m", "yaw_rad"))}
            true = [row.get(k, "") for k in ("true_x_m", "true_y_m", "true_z_m", "true_yaw_rad")]
            step["true"] = tuple(float(v) for v in true) if all(true) else None
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}:{n}: expected the step columns time_s, x_m, y_m, z_m, yaw_rad "
                             f"(got {', '.join(row)[:80]})") from None
        if not np.all(np.isfinite([step["time_s"], *step["pose"]])):
            continue  # a row of a failing run may hold NaN: nothing to draw
        out.append(step)
    return out


def _view_transform(config: dict[str, Any]) -> np.ndarray:
    """T_camera_view of the recorded view (the first of ``retarget.views_yaw_deg``)."""
    from ..geometry import make_transform
    from ..retarget import view_rotation

    retarget = config.get("retarget") or {}
    yaws = retarget.get("views_yaw_deg") or [0.0]
    return make_transform(view_rotation(float(yaws[0]), float(retarget.get("views_pitch_deg") or 0.0)))


class PlanRecorder:
    """In-process hook plugin (``--fly``): each plan's path and a map snapshot every ``map_period_s``."""

    def __init__(self, map_period_s: float = 2.0) -> None:
        self.map_period_s = map_period_s
        self.plans: list[tuple[float, np.ndarray]] = []
        self.maps: list[tuple[float, np.ndarray]] = []
        self._last_map_s = -np.inf

    @hookimpl
    def mononav_plan_computed(self, run: Run, state: VehicleState, result: Plan | Stop) -> None:
        path = getattr(result, "path_world_m", None)
        if path is not None and len(path):
            self.plans.append((float(state.time_s), np.array(path, dtype=float).reshape(-1, 3)))
        if self.map_period_s > 0 and state.time_s - self._last_map_s >= self.map_period_s:
            self._last_map_s = float(state.time_s)
            self.maps.append((float(state.time_s), np.asarray(run.components.map.occupied_points(), dtype=np.float32).copy()))


def export_run_mcap(run_dir: str | os.PathLike[str], output: str | os.PathLike[str],
                    plans: Sequence[tuple[float, np.ndarray]] = (),
                    maps: Sequence[tuple[float, np.ndarray]] = ()) -> dict[str, Any]:
    """Write ``run_dir`` as MCAP to ``output`` (atomically); returns message counts per topic."""
    from ..atomic import atomic_path
    from ..config import load_yaml
    from ..datasets.foxglove_mcap import WORLD_FRAME, McapWriter, read_ply_points
    from ..datasets.mononav import read_mononav
    from ..geometry import pose_2d

    run_dir, output = Path(run_dir), Path(output)
    if not _is_run_folder(run_dir):
        raise InputError(f"{run_dir}: not a run folder (expected config.yaml with steps.csv or recording/, "
                         "as `mononav run` writes)")
    config = load_yaml(run_dir / "config.yaml")
    summary: dict[str, Any] = {}
    if (run_dir / "summary.json").is_file():
        try:
            summary = json.loads((run_dir / "summary.json").read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{run_dir / 'summary.json'}: not valid JSON ({exc})") from None
    steps = _read_steps(run_dir / "steps.csv")
    recording = None
    if (run_dir / "recording" / "crazyflie-rgb-images").is_dir():
        recording = read_mononav(run_dir / "recording", lenient=True)  # a run cut short may lack its last files

    events: list[tuple[float, int, Callable[..., Any]]] = []  # (time, order, write) sorted before writing

    def at(time_s: float, write: Callable[..., Any]) -> None:
        events.append((float(time_s), len(events), write))

    times = [s["time_s"] for s in steps] + ([f.timestamp_s for f in recording] if recording is not None else [])
    t0 = min(times) if times else 0.0
    t_end = max(times) if times else 0.0
    goal = summary.get("goal_world_m")
    if goal is not None:
        at(t0, lambda w: w.pose_in_frame("/goal", t0, pose_2d(*goal, 0.0)))  # type: ignore[call-arg]  # mypy cannot count a starred list (x, y, z)
    if recording is not None:
        camera, view_camera = recording.camera, recording.depth_camera
        T_camera_view = _view_transform(config)
        if view_camera is not None:
            at(t0, lambda w: w.transform("/tf", t0, "camera", "view", T_camera_view))
        for f in recording:
            def frame(w: Any, f: Any = f) -> None:
                t = f.timestamp_s
                w.transform("/tf", t, WORLD_FRAME, "camera", f.T_world_camera)
                w.compressed_image("/camera/image", t, "camera", Path(f.image_path).read_bytes(), "jpeg")
                w.calibration("/camera/calibration", t, "camera", camera)
                if view_camera is not None and f.depth_image_path is not None:
                    w.compressed_image("/view/image", t, "view", Path(f.depth_image_path).read_bytes(), "jpeg")
                    w.calibration("/view/calibration", t, "view", view_camera)
                if view_camera is not None and f.has_depth:
                    w.depth_image("/view/depth", t, "view", f.load_depth())
            at(f.timestamp_s, frame)
    flown, true_path, last_path_s = [], [], -np.inf
    for k, s in enumerate(steps):
        T = pose_2d(*s["pose"])
        flown.append(T)
        if s["true"] is not None:
            true_path.append(pose_2d(*s["true"]))

        def step(w: Any, s: dict[str, Any] = s, T: np.ndarray = T,
                 T_true: Optional[np.ndarray] = true_path[-1] if s["true"] is not None else None) -> None:
            w.transform("/tf", s["time_s"], WORLD_FRAME, "body", T)
            w.pose_in_frame("/pose/estimated", s["time_s"], T)
            if T_true is not None:
                w.transform("/tf", s["time_s"], WORLD_FRAME, "body_true", T_true)
                w.pose_in_frame("/pose/true", s["time_s"], T_true)
        at(s["time_s"], step)
        if s["time_s"] - last_path_s >= PATH_PERIOD_S or k == len(steps) - 1:
            last_path_s = s["time_s"]
            at(s["time_s"], lambda w, t=s["time_s"], a=list(flown), b=list(true_path): (
                w.path("/path/flown", t, a), b and w.path("/path/true", t, b)))
    for t, path in plans:
        poses = [pose_2d(*p, 0.0) for p in path]  # type: ignore[call-arg]  # mypy cannot count a starred row (x, y, z)
        at(t, lambda w, t=t, poses=poses: w.path("/plan/path", t, poses))
    for t, points in maps:
        at(t, lambda w, t=t, points=points: w.point_cloud("/map", t, points))
    map_points = read_ply_points(run_dir / "map_occupied.ply") if (run_dir / "map_occupied.ply").is_file() else None
    if map_points is not None:
        at(t_end, lambda w: w.point_cloud("/map", t_end, map_points))
    if not events:
        raise InputError(f"{run_dir}: nothing to export (no steps, no recorded frames, no map)")
    events.sort(key=lambda e: (e[0], e[1]))
    output.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_path(output) as tmp:
            with open(tmp, "wb") as stream:
                writer = McapWriter(stream)
                for _, _, write in events:
                    write(writer)
                writer.close()
    except OSError as exc:  # a full disk (24 N5): one line, exit 1; the temporary file is gone
        from .command_outputs import OutputWriteError

        raise OutputWriteError(f"{output}: cannot write the export ({exc.strerror or exc}); nothing is kept "
                               "under its name") from None
    return {"output": str(output), "messages": dict(sorted(writer.counts.items())),
            "frames": len(recording) if recording is not None else 0, "steps": len(steps),
            "skipped": list(recording.skipped) if recording is not None else []}


def _output_for(run_dir: Path, given: Optional[Path], overwrite: bool) -> Path:
    from .command_outputs import check_writable

    output = Path(given) if given is not None else run_dir.resolve().parent / f"{run_dir.resolve().name}.mcap"
    if output.exists() and output.is_dir():
        raise InputError(f"{output}: --output is a folder, expected an .mcap file name")
    if output.exists() and not overwrite:
        raise InputError(f"{output}: exists; pass --overwrite to replace it or choose another --output")
    check_writable(output.parent if output.parent != Path("") else Path("."))
    return output


def _print(report: dict[str, Any]) -> None:
    counts = report["messages"]
    print(f"frames={report['frames']} steps={report['steps']} messages={sum(counts.values())} "
          f"topics={','.join(counts)}")
    print(f"outputs: {report['output']}")


def _cmd_export(args: argparse.Namespace) -> int:
    if args.format != "mcap":  # argparse's choices already refuse others; kept for callers of _cmd_export
        raise InputError(f"--format: expected mcap, got {args.format!r}")
    source = Path(args.source)
    if not args.fly:
        if not source.exists():
            raise InputError(f"{source}: run folder not found")
        _print(export_run_mcap(source, _output_for(source, args.output, args.overwrite)))
        return 0
    return _fly_and_export(args, source)


def _fly_and_export(args: argparse.Namespace, config_path: Path) -> int:
    from ..cli import plugin_registry
    from ..config import load_config
    from ..progress import ProgressLines, progress_mode
    from ..runner import execute_run, new_run_dir
    from ..signals import RunInterrupted, SignalGuard, exit_status_for

    from ..datasets.foxglove_mcap import require_libraries

    if args.map_period_s < 0:
        raise InputError(f"--map-period-s: expected seconds >= 0, got {args.map_period_s}")
    require_libraries()  # before flying, not after
    capture = PlanRecorder(args.map_period_s)
    with SignalGuard() as signals:
        try:
            registry = plugin_registry(args)
            config = load_config(config_path, registry, args.overrides)
            run_dir = Path(args.run_output) if args.run_output else new_run_dir(config, args.overrides)
            output = _output_for(run_dir, args.output, args.overwrite)
            mode = progress_mode(config.output.progress)  # as `mononav run`: plain lines off a terminal
            summary, _ = execute_run(config, registry, run_dir, extra_plugins=[capture, *([ProgressLines()] if mode == "lines" else [])],
                                     progress=mode == "bar", signals=signals)
        except RunInterrupted as exc:
            print(f"mononav: interrupted by {exc.signal_name} before the run started", file=sys.stderr)
            return exit_status_for(exc.signal_name)
    print(" ".join(f"{k}={summary.get(k)}" for k in ("outcome", "progress_to_goal", "collisions", "frames", "replans")))
    print(f"run: {run_dir}")
    _print(export_run_mcap(run_dir, output, plans=capture.plans, maps=capture.maps))
    from ..outcomes import run_exit_status

    status, line = run_exit_status(summary, signals.first_signal)  # as `mononav run`: a failed landing 3
    if line:
        print(line, file=sys.stderr)
    return status


def add_command(subparsers: CommandSet) -> None:
    p = subparsers.add_parser(
        "export",
        help="write a run folder as MCAP (Foxglove schemas) with frames, depth, poses, map and paths",
        description="Export a run folder to MCAP for Foxglove and ROS tools; with --fly, fly a config first and "
                    "also keep every plan's path and a growing map.",
    )
    p.add_argument("source", metavar="RUN", help="a run folder (or, with --fly, a config to fly)")
    p.add_argument("--format", choices=["mcap"], default="mcap", help="output format (default mcap)")
    p.add_argument("--output", type=Path, help="the .mcap file (default: <RUN>.mcap beside the run folder)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--fly", action="store_true", help="RUN is a config: fly it (a normal run), then export at run end")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="with --fly: override a config value (repeatable)")
    p.add_argument("--run-output", type=Path, help="with --fly: the run folder (default: output.dir/<time>-<config name>)")
    p.add_argument("--map-period-s", type=float, default=2.0,
                   help="with --fly: seconds between map snapshots on /map (0: only the final map)")
    p.set_defaults(func=_cmd_export)
