"""``mononav replay RUN_OR_DATASET``: the planner over a recorded flight, drawn frame by frame.

The recording (a run folder's ``recording/`` or any dataset) is played by the ``dataset``
vehicle. At every recorded pose the configured planner plans over the map and the step is
drawn from above: the map, the path so far, every candidate (feasible / infeasible), the
chosen primitive or the planner's path, and the goal. PNG frames and an MP4 (imageio-ffmpeg)
are written headless; ``replay.csv`` / ``replay.json`` hold the choices.

Map modes:
- ``incremental`` (default): frames are fused as they come (the same FramePipeline as a live
  run), so each step sees the map the live run had at that frame and the choices can be
  compared with the run's;
- ``final``: the map is loaded (``--map FILE``, or the run folder's saved map) or, without
  one, rebuilt from the whole recording first; every pose is then planned over the finished
  map (what the original's simulate.py showed).

The goal: the config's ``run.goal_m``; for a run folder whose config says ``vehicle``, the goal
the live run used (from its summary.json); for a plain dataset, the recording's last position.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, TextIO, TypedDict

import numpy as np
from numpy.typing import ArrayLike

from ..episode.provenance import provenance
from ..errors import ConfigError, InputError, MonoNavError, PluginFailure
from ..progress import progress_enabled
from ..signals import RunInterrupted, SignalGuard, exit_status_for
# The step log, its drawing and the video live in replay_log.py (issue 25 item 1); importable from here too.
from .replay_log import CSV_COLUMNS, ReplayDrawer, ReplayLog, _FrameCounter, mp4_incomplete  # noqa: F401
from .command_outputs import Inputs, OutputWriteError, _write_error_line, default_output, output_names, prepare_output
from .playback_config import (
    add_dataset_arguments, playback_request, recording_config, registry_with_recorded_depth, ros_overrides,
)
from .reconstruct import _json_default

if TYPE_CHECKING:
    from ..cli import CommandSet
    from ..config import RunConfig


# What replay writes (an earlier replay's are replaced only with --overwrite, and only in a
# folder replay wrote).
REPLAY_OUTPUTS = ("replay.csv", "replay.json", "replay.mp4", "frames", "config.yaml")
DEPTH_HINT = "--set 'depth={type: multiview}'"  # weight-free depth from the recorded images


class RunFolder(TypedDict):
    """A run folder's recording, config file and summary (empty when it wrote none)."""

    recording: Path
    config: Path
    summary: dict[str, Any]


class _Logged(TypedDict):
    """What the replay got to before it failed: its steps, and the write error of its hook."""

    steps: int
    write_error: Optional[OSError]


def find_run(folder: Path) -> Optional[RunFolder]:
    """{'recording', 'config', 'summary'} when ``folder`` is a run folder, else None."""
    folder = Path(folder)
    recording = folder / "recording"
    if (folder / "config.yaml").is_file() and recording.is_dir():
        summary: dict[str, Any] = {}
        if (folder / "summary.json").is_file():
            try:
                summary = json.loads((folder / "summary.json").read_text())
            except json.JSONDecodeError as exc:
                raise InputError(f"{folder / 'summary.json'}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
        return {"recording": recording, "config": folder / "config.yaml", "summary": summary}
    return None


def _raise_if_failed(summary: dict[str, Any], signals: Optional[SignalGuard] = None,
                     interrupted_ok: bool = False) -> Optional[str]:
    """A playback that failed or was interrupted ends the command as a live run would. With
    ``interrupted_ok`` an interruption is returned (the signal's name) so that what was replayed is
    saved first (then :class:`RunInterrupted`), as ``run`` lands and saves."""
    if summary["outcome"] == "error":
        raise PluginFailure(summary.get("error") or summary.get("reason") or "replay failed")
    if summary["outcome"] == "interrupted":
        name = getattr(signals, "first_signal", None) or "SIGINT"
        if interrupted_ok:
            return name
        raise RunInterrupted(name)
    return None


def replay(
    config: RunConfig,
    output: Path,
    mode: str = "incremental",
    map_file: Optional[Path] = None,
    goal_world_m: Optional[ArrayLike] = None,
    draw: bool = True,
    video: bool = True,
    fps: float = 5.0,
    every: int = 1,
    progress: bool = False,
    stream: Optional[TextIO] = None,
    overwrite: bool = False,
    inputs: Inputs = (),
    created: bool = False,
    signals: Optional[SignalGuard] = None,
) -> dict[str, Any]:
    """Plan at every recorded pose; write replay.csv / replay.json and (with ``draw``) the frames.

    Built on the run machinery (:class:`~mononav_core.playback.PlaybackRun`): the same assembly,
    pipeline, plugin calls and hook dispatch as a live run; the drawing and the CSV are the
    :class:`ReplayLog` hook plugin. Installed hook plugins (recorders, viewers of live runs) are
    not loaded: a replay is not a flight."""
    from ..output_folders import remove_own_outputs

    if mode not in ("incremental", "final"):
        raise ValueError(f"mode must be incremental or final, got {mode!r}")
    output = Path(output)
    prepare_output(output, overwrite=overwrite, names=REPLAY_OUTPUTS, command="replay", pattern=None, inputs=inputs)
    logged: _Logged = {"steps": 0, "write_error": None}
    try:
        return _replay(config, output, mode, map_file, goal_world_m, draw, video, fps, every, progress, stream, logged,
                       signals)
    except BaseException as exc:
        if isinstance(exc, RunInterrupted) and (output / "replay.json").exists():
            raise  # interrupted mid-replay: what was replayed is saved (replay.json says "interrupted")
        written = exc if isinstance(exc, OSError) else logged["write_error"]
        if isinstance(written, OSError):  # a full disk (also inside the replay's own hook): nothing it wrote is kept
            remove_own_outputs(output, output_names(output, REPLAY_OUTPUTS), created)
            raise OutputWriteError(_write_error_line(output, written)) from None
        if logged["steps"] and isinstance(exc, PluginFailure):
            # A plugin failed mid-replay: the steps before it stay in replay.csv (no replay.json,
            # so nothing reads as a finished replay), and the line says where.
            raise PluginFailure(f"{exc}; the {logged['steps']} step(s) before it are in {output / 'replay.csv'}",
                                kind=exc.kind, name=exc.name, frame=exc.frame) from None
        # Refused or failed before it planned: none of its outputs (and no folder it made) stay.
        remove_own_outputs(output, output_names(output, REPLAY_OUTPUTS), created)
        raise


def _replay(config: RunConfig, output: Path, mode: str, map_file: Optional[Path], goal_world_m: Optional[ArrayLike],
            draw: bool, video: bool, fps: float, every: int, progress: bool, stream: Optional[TextIO], logged: _Logged,
            signals: Optional[SignalGuard] = None) -> dict[str, Any]:
    from tqdm import tqdm

    from ..assembly import build_components
    from ..atomic import write_text_atomic
    from ..hooks import make_plugin_manager
    from ..playback import PlaybackRun

    components = build_components(config, output, uses_depth=(mode != "final"))
    log = None
    try:
        vehicle = components.vehicle
        recording = vehicle.playback_recording()
        if recording is None:
            raise ConfigError(f"{config.source}: vehicle {components.names['vehicle']!r} plays no recording "
                              f"(replay needs a vehicle that provides 'playback')")
        plan_map, map_source = None, "incremental"
        if mode == "final":
            if map_file is not None:
                try:
                    # The config's map class (components.map was built from it): a typed MapBackend.
                    plan_map = type(components.map).load(Path(map_file), components.map.context)
                except (OSError, ValueError) as exc:
                    raise InputError(f"{map_file}: cannot load as a {components.names['map']} map ({exc})") from None
                map_source = str(map_file)
            else:
                bar = tqdm(total=len(recording), unit="frame", desc="rebuild map", disable=not progress, file=stream or sys.stderr)
                try:
                    rebuild = PlaybackRun(config, components, make_plugin_manager(None, extra=[("mononav-progress", _FrameCounter(bar))]),
                                          output, plan_every_frame=False, signals=signals)
                    _raise_if_failed(rebuild.execute(), signals)
                finally:
                    bar.close()
                map_source = "rebuilt from the recording"
        if goal_world_m is None:
            goal = config.run.goal_m
            goal_world_m = vehicle.default_goal_world_m if goal == "vehicle" else (None if goal is None else np.asarray(goal, float))
        goal_world_m = None if goal_world_m is None else np.asarray(goal_world_m, dtype=float)
        log = ReplayLog(output, recording, goal_world_m, components.names["planner"], draw, video, fps, every, progress, stream)
        run = PlaybackRun(config, components, make_plugin_manager(None, extra=[("mononav-replay", log)]), output,
                          fuse=(mode == "incremental"), plan_map=plan_map, goal_world_m=goal_world_m, signals=signals)
        interrupted = _raise_if_failed(run.execute(), signals, interrupted_ok=True)
        rows = log.rows
        plans = [r for r in rows if r["result"] == "plan"]
        chosen_counts: dict[str, int] = {}
        for r in plans:
            key = str(r["chosen_index"]) if r["chosen_index"] != "" else "path"
            chosen_counts[key] = chosen_counts.get(key, 0) + 1
        summary = {
            "dataset": str(recording.path),
            "mode": mode,
            "map_source": map_source,
            "steps": len(rows),
            "plans": len(plans),
            "stops": len(rows) - len(plans),
            "chosen_counts": dict(sorted(chosen_counts.items())),
            "choices_by_frame": {str(k): v for k, v in log.choices.items()},
            "goal_world_m": None if goal_world_m is None else [round(float(v), 4) for v in goal_world_m],
            "plugins": dict(components.names),
            "map": components.map.stats(),
            "timings_ms": run.summary.get("timings_ms", {}),
            "interrupted": interrupted,  # the signal that ended the replay early (null: it ran to its end)
            "outputs": {
                "csv": str(output / "replay.csv"),
                "frames": str(output / "frames") if draw else None,
                "video": str(output / "replay.mp4") if log.writer is not None else None,
            },
            "provenance": provenance(config),  # version, commit, date, command line, config.yaml's hash
        }
        if log is not None:
            log.close(keep=True)  # the video and the CSV complete before the report that lists them
            log = None
        write_text_atomic(output / "config.yaml", config.to_yaml())
        write_text_atomic(output / "replay.json", json.dumps(summary, indent=2, default=_json_default))
        if interrupted is not None:
            raise RunInterrupted(interrupted)
        return summary
    finally:
        if log is not None:
            logged["steps"], logged["write_error"] = len(log.rows), log.write_error
            try:
                log.close()
            except OSError as exc:
                logged["write_error"] = logged["write_error"] or exc
        components.close()


def _with_fix_hint(exc: MonoNavError, config: RunConfig, args: argparse.Namespace, run: Optional[RunFolder],
                   dataset: Path) -> MonoNavError:
    """The config's depth needs ground truth the recording lacks (a default-config run flew
    the simulator's oracle depth): the same line with the fix (issue 26 item 4, issue 24 N31)."""
    from ..interfaces import GROUND_TRUTH

    depth_cls = config.components["depth"].cls
    said = str(exc).replace("-", "_")
    if GROUND_TRUTH not in getattr(depth_cls, "requires", frozenset()) or GROUND_TRUTH not in said:
        return exc
    saved_map = bool(run and run["summary"].get("artifacts", {}).get("map"))
    if (args.final_map or args.map) and saved_map and not args.use_run_map:
        fix = "add --use-run-map to plan over the map the run saved, or rebuild it with " + DEPTH_HINT
    elif (Path(dataset) / "kinect-depth-images").is_dir() and not args.use_recorded_depth:
        fix = "add --use-recorded-depth (the recording holds depth) or " + DEPTH_HINT
    else:
        fix = "replay with depth estimated from the images: " + DEPTH_HINT + (
            "; or --final-map --use-run-map to plan over the map the run saved" if saved_map and not args.final_map else "")
    return ConfigError(f"{exc}; {fix}")  # a choice of the user's: exit 2, as for any config mistake


def run_replay(args: argparse.Namespace) -> int:
    from ..datasets.rosbag import is_rosbag

    source = Path(args.source)
    if not source.is_dir() and not is_rosbag(source):
        raise InputError(f"{source}: run or dataset folder not found (nor a ROS bag file)")
    for name in ("stride", "max_frames", "every"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise InputError(f"--{name.replace('_', '-')}: expected a positive integer, got {value}")
    if args.fps <= 0:
        raise InputError(f"--fps: expected a positive number, got {args.fps}")
    from ..cli import plugin_registry

    registry = registry_with_recorded_depth(plugin_registry(args))
    run = find_run(source)
    dataset = run["recording"] if run else source
    request = playback_request(args, args.use_recorded_depth)
    base: Optional[dict[str, Any]] = None
    base_source = "<defaults>"
    if run and args.config is None:
        from ..config import load_yaml

        base, base_source = load_yaml(run["config"]), str(run["config"])
    config = recording_config(dataset, args.config, list(args.overrides) + ros_overrides(args), registry, request, args.use_recorded_depth,
                              base=base, source=base_source,
                              config_dir=source if base is not None else None, player=args.player)
    goal = None
    if run and config.run.goal_m == "vehicle" and run["summary"].get("goal_world_m") is not None:
        goal = np.asarray(run["summary"]["goal_world_m"], dtype=float)  # the live run's goal
    map_file = Path(args.map) if args.map else None
    mode = "final" if (args.final_map or map_file is not None) else "incremental"
    if mode == "final" and map_file is None and run and args.use_run_map:
        saved = run["summary"].get("artifacts", {}).get("map")
        if not saved:
            raise InputError(f"{source / 'summary.json'}: the run saved no map (artifacts.map missing)")
        map_file = Path(saved)
    inputs = [source, dataset]
    output, created = (Path(args.output), False) if args.output else (default_output(config, "replay", source, inputs), True)
    progress = progress_enabled(config.output.progress)
    try:
        with SignalGuard() as signals:  # SIGINT / SIGTERM / SIGHUP: end the playback, save what was replayed
            summary = replay(config, output, mode=mode, map_file=map_file, goal_world_m=goal, draw=not args.no_draw,
                             video=not args.no_video, fps=args.fps, every=args.every or 1, progress=progress,
                             overwrite=args.overwrite, inputs=inputs, created=created, signals=signals)
    except RunInterrupted as exc:
        saved = (output / "replay.json").exists()
        print(f"mononav: replay interrupted by {exc.signal_name}" + (f"; what was replayed is saved in {output}" if saved else ""),
              file=sys.stderr)
        return exit_status_for(exc.signal_name)
    except (ConfigError, PluginFailure) as exc:
        raise _with_fix_hint(exc, config, args, run, dataset) from None
    finally:
        if created and output.is_dir() and not any(output.iterdir()):
            output.rmdir()  # refused before it began: no empty folder left
    print(f"steps={summary['steps']} plans={summary['plans']} stops={summary['stops']} mode={mode} "
          f"map={summary['map_source']} chosen={summary['chosen_counts']}")
    print(f"outputs: {output}")
    return 0


def add_command(subparsers: CommandSet) -> None:
    p = subparsers.add_parser(
        "replay",
        help="run the planner at every pose of a recorded run or dataset; draw PNG frames and an MP4",
        description="Step through recorded poses, plan at each, and draw candidates and choices over the map (headless).",
    )
    p.add_argument("source", metavar="RUN_OR_DATASET", help="a run folder (with recording/), a dataset folder or a ROS bag")
    add_dataset_arguments(p)
    p.add_argument("--output", type=Path, help="output folder (default: RUN_OR_DATASET/replay)")
    p.add_argument("--use-recorded-depth", action="store_true", help="fuse the recording's own depth instead of estimating it")
    p.add_argument("--final-map", action="store_true", help="plan over the finished map (rebuilt first unless --map / --use-run-map)")
    p.add_argument("--map", help="a saved map file of the configured backend (implies --final-map)")
    p.add_argument("--use-run-map", action="store_true", help="with --final-map on a run folder: load the map the run saved")
    p.add_argument("--every", type=int, help="draw every N-th step (default every step)")
    p.add_argument("--fps", type=float, default=5.0, help="video frame rate (default 5)")
    p.add_argument("--no-video", action="store_true", help="PNG frames only")
    p.add_argument("--no-draw", action="store_true", help="no pictures: replay.csv / replay.json only")
    p.set_defaults(func=run_replay)
