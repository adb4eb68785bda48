"""The run recorder: a hook plugin that writes the run folder.

Contents: config.yaml (resolved), summary.json, steps.csv (one row per flown setpoint),
frames.csv (one row per processed frame), the map (backend file + PLY), top_down.png, and the
frames and poses in the MonoNav dataset layout (so the run can be replayed offline).
summary.json is written before the slower artifacts, so an error there loses nothing.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .hooks import hookimpl

STEP_COLUMNS = [
    "step", "time_s", "replan", "x_m", "y_m", "z_m", "yaw_rad", "true_x_m", "true_y_m", "true_z_m", "true_yaw_rad",
    "vx_m_s", "vy_m_s", "yaw_rate_rad_s", "height_m", "duration_s", "collision", "event",
]
FRAME_COLUMNS = ["frame", "timestamp_s", "x_m", "y_m", "z_m", "valid_depth_fraction", "retarget_ms", "depth_ms", "integrate_ms"]


class RunRecorder:
    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._steps = None
        self._frames = None
        self._writer = None
        self.record_frames = True
        self.record_views = False

    @hookimpl
    def mononav_run_start(self, run):
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / "config.yaml").write_text(run.config.to_yaml())
        out = run.config.output
        self.record_frames, self.record_views = out.record_frames, out.record_views
        self._steps_file = open(self.folder / "steps.csv", "w", newline="")
        self._steps = csv.writer(self._steps_file)
        self._steps.writerow(STEP_COLUMNS)
        self._frames_file = open(self.folder / "frames.csv", "w", newline="")
        self._frames = csv.writer(self._frames_file)
        self._frames.writerow(FRAME_COLUMNS)
        if self.record_frames or self.record_views:
            from .datasets.mononav import MonoNavWriter

            self._writer = MonoNavWriter(self.folder / "recording")
            self._writer.write_intrinsics(run.components.vehicle.camera)

    @hookimpl
    def mononav_frame_processed(self, run, record):
        frame = record.observation.frame
        p = frame.T_world_camera[:3, 3]
        valid = float(np.mean([d.valid.mean() for d in record.depths])) if record.depths else 0.0
        t = record.timings_ms
        self._frames.writerow([frame.index, f"{frame.timestamp_s:.4f}", *(f"{v:.4f}" for v in p), f"{valid:.4f}",
                               *(f"{t.get(k, 0.0):.3f}" for k in ("retarget_ms", "depth_ms", "integrate_ms"))])
        if self._writer is not None:
            if self.record_frames:
                self._writer.write_frame(frame.index, frame.image, frame.T_world_camera, timestamp_s=frame.timestamp_s)
            if self.record_views and record.views:
                self._writer.write_kinect(frame.index, record.views[0].image, record.depths[0].depth_m,
                                          camera=record.views[0].camera)

    @hookimpl
    def mononav_step(self, run, record):
        s, t, sp = record.state, record.true_state, record.setpoint
        true = [f"{v:.4f}" for v in (*t.position_m, t.yaw_rad)] if t is not None else ["", "", "", ""]
        self._steps.writerow([
            record.step, f"{record.time_s:.4f}", record.replan, *(f"{v:.4f}" for v in (*s.position_m, s.yaw_rad)), *true,
            f"{sp.vx_m_s:.4f}", f"{sp.vy_m_s:.4f}", f"{sp.yaw_rate_rad_s:.4f}", f"{sp.height_m:.4f}", f"{sp.duration_s:.4f}",
            int(record.events.collision), record.events.message,
        ])

    @hookimpl(trylast=True)
    def mononav_run_end(self, run, summary):
        for f in (getattr(self, "_steps_file", None), getattr(self, "_frames_file", None)):
            if f is not None:
                f.close()
        summary["run_dir"] = str(self.folder)
        self._write_summary(summary)
        artifacts, errors = {}, {}
        out = run.config.output
        map_ = run.components.map
        if out.save_map:
            try:
                artifacts["map"] = str(map_.save(self.folder / "map"))
            except Exception as exc:
                errors["map"] = f"{type(exc).__name__}: {exc}"
            try:
                artifacts["ply"] = [str(p) for p in map_.export_ply(self.folder, "map")]
            except Exception as exc:
                errors["ply"] = f"{type(exc).__name__}: {exc}"
        if out.plot:
            try:
                from .plotting import plot_top_down

                paths = {"estimated path": np.array(run.path_estimated)}
                if run.path_true:
                    paths["true path"] = np.array(run.path_true)
                start = run.path_true[0] if run.path_true else (run.path_estimated[0] if run.path_estimated else None)
                plot_top_down(self.folder / "top_down.png", map_.occupied_points(), paths, start, run.goal_world_m,
                              title=f"{summary['outcome']}: progress {summary.get('progress_to_goal')}")
                artifacts["top_down"] = str(self.folder / "top_down.png")
            except Exception as exc:
                errors["top_down"] = f"{type(exc).__name__}: {exc}"
        summary["artifacts"] = artifacts
        if errors:
            summary["artifact_errors"] = errors
        self._write_summary(summary)

    def _write_summary(self, summary: dict) -> None:
        tmp = self.folder / "summary.json.tmp"
        tmp.write_text(json.dumps(summary, indent=2))
        tmp.replace(self.folder / "summary.json")
