"""``mononav view``: a recording built after the fact from a run folder or a dataset.

A run folder (what ``mononav run`` writes) gives the recorded frames and poses, the steps
(estimated and true path, phases, events), the per-frame timings and valid-depth share, the
final map (``map_occupied.ply``) and the summary (outcome, stop code, recoveries). A MonoNav
or TUM recording gives its frames, camera poses and, where it has them, depth images. What a
run folder does not keep (the candidates of each replan) is only in a live ``flight.rrd``.
"""

from __future__ import annotations

import bisect
import csv
import json
from pathlib import Path
from typing import Optional

import numpy as np

from mononav_core.errors import InputError
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import invert
from mononav_core.plyio import read_ply_points

from . import entities as E
from .settings import RerunParams


T_CAMERA_BODY = invert(T_BODY_CAMERA_FORWARD)


def is_run_folder(folder: Path) -> bool:
    return (folder / "config.yaml").is_file() and ((folder / "steps.csv").is_file() or (folder / "recording").is_dir())


def _rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f))
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None


def _float(row: dict, key: str) -> Optional[float]:
    try:
        v = float(row.get(key, ""))
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def _T_from_xyz_yaw(x, y, z, yaw) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def build_recording(source: Path, rrd_path: Path, params: Optional[RerunParams] = None, mode: str = "save",
                    stride: int = 1, map_ply: Optional[Path] = None) -> dict:
    """Write ``rrd_path`` from ``source`` (run folder or dataset); returns counts of what was logged
    and, as ``stream``, the :class:`~mononav_rerun.stream.Stream` (end it with ``close_stream``)."""
    from mononav_core.datasets import read_recording

    from .stream import open_stream
    from .logger import FlightLogger

    params = params or RerunParams()
    source = Path(source)
    if not source.is_dir():
        raise InputError(f"{source}: not found (expected a run folder or a MonoNav / TUM dataset folder)")
    run = is_run_folder(source)
    summary: dict = {}
    if run:
        try:
            summary = json.loads((source / "summary.json").read_text()) if (source / "summary.json").is_file() else {}
        except (OSError, ValueError) as exc:
            raise InputError(f"{source / 'summary.json'}: cannot read ({type(exc).__name__}: {exc})") from None
        rec_dir = source / "recording"
        recording = read_recording(rec_dir, lenient=True) if (rec_dir / "crazyflie-rgb-images").is_dir() else None
    else:
        recording = read_recording(source, lenient=True)
    if recording is not None:
        recording = recording.select(stride=max(1, int(stride)))
    from .blueprint import eye_for

    first = np.asarray(recording[0].T_world_camera)[:3, 3] if recording is not None and len(recording) else None
    live = open_stream(params, mode, rrd_path, views=1, recording_id=source.name,
                       eye=eye_for(summary.get("start_world_m", first), summary.get("goal_world_m")))
    stream = live.rec
    if stream is None:
        raise InputError(f"{source}: nothing to write to (no --output file and no live viewer)")
    lg = FlightLogger(stream, params)
    from mononav_core.episode.provenance import config_file_hash, provenance_for

    # This command's block; the config hash is the recorded run's (a dataset has none).
    config_yaml = source / "config.yaml"
    lg.provenance(provenance_for(config_file_hash(config_yaml) if run and config_yaml.is_file() else None))
    lg.at(0.0, 0)
    lg.world(summary.get("goal_world_m"))
    lg.event(f"built by mononav view from {'run folder' if run else 'dataset'} {source.name}")
    counts = {"frames": 0, "steps": 0, "map_points": 0}

    frames_csv = {int(r["frame"]): r for r in _rows(source / "frames.csv") if r.get("frame", "").isdigit()} if run else {}
    if recording is not None:
        for f in recording:
            lg.at(f.timestamp_s, f.index)
            lg.fisheye(f.load_image())
            depth = f.load_depth() if f.has_depth else None
            image = f.load_depth_image() if depth is not None and f.depth_image_path is not None else None
            if depth is not None:
                lg.view(0, image, depth, recording.depth_camera, f.T_world_camera)
            else:
                lg.camera_pose(f.T_world_camera)
            row = frames_csv.get(f.index)
            if row is not None:
                lg.timings({k: v for k in ("retarget_ms", "depth_ms", "integrate_ms") if (v := _float(row, k)) is not None})
                share = _float(row, "valid_depth_fraction")
                if share is not None and depth is None:
                    lg.rec.log(f"{E.PLOT_VALID}/view0", lg.rr.Scalars(share))
            if not run:  # a dataset's path is its camera track (a forward camera: body = camera axes turned to FLU)
                lg.vehicle(f.T_world_camera @ T_CAMERA_BODY)
            counts["frames"] += 1

    steps = _rows(source / "steps.csv") if run else []
    frame_times = sorted((float(f.timestamp_s), f.index) for f in recording) if recording is not None else []
    start = None
    goal = np.asarray(summary["goal_world_m"]) if summary.get("goal_world_m") else None
    for row in steps:
        t = _float(row, "time_s")
        if t is None:
            continue
        k = bisect.bisect_right(frame_times, (t, float("inf")))
        lg.at(t, frame_times[k - 1][1] if k else 0)
        x, y, z, yaw = (_float(row, k) for k in ("x_m", "y_m", "z_m", "yaw_rad"))
        if None in (x, y, z, yaw):
            continue
        true = [_float(row, k) for k in ("true_x_m", "true_y_m", "true_z_m")]
        true = None if None in true else np.array(true)
        lg.vehicle(_T_from_xyz_yaw(x, y, z, yaw), true)
        here = true if true is not None else np.array([x, y, z])
        start = here if start is None else start
        if goal is not None:
            from mononav_core.metrics import progress_to_goal

            lg.progress(progress_to_goal(start, here, goal))
        if row.get("event"):
            lg.event(f"step {row.get('step')}: {row['event']}")
        counts["steps"] += 1

    end_t = summary.get("sim_time_s") or summary.get("flight_time_s")
    lg.at(end_t if end_t is not None else lg.time_s)
    for entry in summary.get("recovery_log") or []:
        lg.at(entry.get("time_s"))
        lg.event(f"recovery {entry.get('recovery')} after stop [{entry.get('stop_code')}]", "WARN")
    lg.at(end_t if end_t is not None else lg.time_s)
    ply = Path(map_ply) if map_ply is not None else source / "map_occupied.ply"
    if map_ply is not None and not ply.is_file():
        raise InputError(f"{ply}: --map file not found")
    if (run or map_ply is not None) and ply.is_file() and params.max_map_points > 0:
        points = read_ply_points(ply)
        lg.map_points(points, float((summary.get("map") or {}).get("voxel_size_m", 0.05)))
        counts["map_points"] = int(min(len(points), params.max_map_points))
    if summary:
        lg.outcome(summary)
    else:
        lg.paths()  # the whole track at the end (outcome() does this for a run)
    from .stream import end_stream, finish_stream

    if mode == "serve":
        finish_stream(stream, mode)  # served until Ctrl-C: the file is ended by close_stream
    else:
        end_stream(live)  # the file named only if whole (RecordingNotWritten otherwise)
    counts["served"] = live.served
    counts["stream"] = live  # the caller ends it (stream.close_stream), after serving
    return counts
