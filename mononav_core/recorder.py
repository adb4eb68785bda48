"""The run recorder: a hook plugin that writes the run folder.

Contents: config.yaml (resolved), summary.json, steps.csv (one row per flown setpoint),
frames.csv (one row per processed frame), the map (backend file + PLY), top_down.png, and the
frames and poses in the MonoNav dataset layout (so the run can be replayed offline).

What a user can rely on (issue 14):
- The run folder is new: an existing non-empty folder is refused (``overwrite=True`` clears the
  previous run's artifacts first), so stale frames are never merged with new ones; folders are
  created atomically, so two runs never share one (:func:`unique_run_folder`).
- Every CSV row reaches the OS as it is written (no buffering), so a killed process leaves
  every row up to the last one; a write that fails (disk full) is cut back to the last complete
  row, recording stops, and the failure is reported in ``summary.json`` (``record_errors``).
- Every other file is written to a temporary name and renamed, so it is complete or absent.
- summary.json exists from the start (outcome ``running``), padded to reserve its blocks; if the
  disk is full at the end it is rewritten in place within that reservation. When even that is
  impossible the run ends with one line naming the file. The recorder alone writes it: the
  typed ``run.result`` once the flight is over (before the map, so a hung or killed save loses
  nothing), and again with the artifacts.
- ``output.keep`` (everything / summary+map / summary) removes what is not kept at the end.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional

import numpy as np

from .atomic import write_text_atomic, write_with_atomic
from .episode.story import tell_files
from .errors import InputError, MonoNavError
from .hooks import hookimpl

if TYPE_CHECKING:  # annotations only: the loop imports this module
    from .collision_monitor import MonitorDecision
    from .datasets.mononav import MonoNavWriter
    from .loop import Run, StepRecord
    from .summary import RunSummary
    from .pipeline import FrameRecord

__all__ = ["STEP_COLUMNS", "FRAME_COLUMNS", "SUMMARY", "SUMMARY_RESERVED_BYTES", "RUN_ARTIFACTS",
           "RUN_ARTIFACT_GLOBS", "RecorderError", "claim_run_folder", "unique_run_folder", "CsvLog",
           "RunRecorder"]

STEP_COLUMNS = [
    "step", "time_s", "replan", "x_m", "y_m", "z_m", "yaw_rad", "true_x_m", "true_y_m", "true_z_m", "true_yaw_rad",
    "vx_m_s", "vy_m_s", "yaw_rate_rad_s", "height_m", "duration_s", "collision", "event",
    # The collision monitor's intervention on this setpoint (empty: none): zone slowdown / stop,
    # the scale applied, what limited it (depth, map, unseen), the path length clear before it.
    "monitor_zone", "monitor_scale", "monitor_source", "monitor_free_m",
]
FRAME_COLUMNS = ["frame", "timestamp_s", "x_m", "y_m", "z_m", "valid_depth_fraction", "retarget_ms", "depth_ms", "integrate_ms"]
SUMMARY = "summary.json"
SUMMARY_RESERVED_BYTES = 64 * 1024  # a summary is ~3 kB; every write keeps this size so it can be rewritten on a full disk
# What a previous run left in its folder (cleared by overwrite=True; nothing else is touched).
RUN_ARTIFACTS = ("config.yaml", SUMMARY, "steps.csv", "frames.csv", "top_down.png", "recording")
RUN_ARTIFACT_GLOBS = ("map*",)


class RecorderError(MonoNavError):
    """The run folder cannot be written; exit status 1 (the vehicle has landed by then)."""


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def claim_run_folder(folder: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Create ``folder`` for a run (parents too). An existing empty folder is taken; a non-empty
    one is refused unless ``overwrite`` (then the previous run's artifacts are removed)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True)
        return folder
    except FileExistsError:
        if not folder.is_dir():
            raise InputError(f"{folder}: exists and is not a folder; set output.dir or --output to a folder") from None
    except OSError as exc:
        raise InputError(f"{folder}: cannot create the run folder ({_why(exc)}); "
                         "set output.dir or --output to a writable folder") from None
    if any(folder.iterdir()):
        if not overwrite:
            raise InputError(f"{folder}: run folder exists and is not empty; choose another --output "
                             "or pass --overwrite to replace the previous run")
        _clear_previous_run(folder)
    return folder


def unique_run_folder(base: str | os.PathLike[str]) -> Path:
    """Create and return ``base`` or, if taken, ``base-2``, ``base-3``...: the mkdir is the claim,
    so concurrent runs of one config never share a folder (no check-then-create race)."""
    base = Path(base)
    n = 1
    while True:
        path = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            path.mkdir(parents=True)
            return path
        except FileExistsError:
            n += 1
        except OSError as exc:
            raise InputError(f"{path}: cannot create the run folder ({_why(exc)}); "
                             "set output.dir or --output to a writable folder") from None


def _clear_previous_run(folder: Path) -> None:
    # Only in a folder that holds a run, only its artefacts (issue 24 N4; mononav_core/output_folders.py).
    from .output_folders import clear_previous_run

    clear_previous_run(folder, RUN_ARTIFACTS)


class CsvLog:
    """A CSV file written one complete row at a time, unbuffered. After a failed write the file
    is cut back to its last complete row and further rows are dropped (``error`` says why)."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        self.path = Path(path)
        self.error: Optional[str] = None
        self.rows = 0
        self._fd: Optional[int] = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._good = 0
        self.write(columns, header=True)

    def write(self, row: list[Any], header: bool = False) -> bool:
        if self._fd is None:
            return False
        buf = io.StringIO()
        csv.writer(buf).writerow(row)
        data = buf.getvalue().encode("utf-8")
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as exc:
            self.error = f"{self.path.name}: {_why(exc)} after {self.rows} rows; later rows dropped"
            try:
                os.ftruncate(self._fd, self._good)
            except OSError:
                pass
            self.close()
            return False
        self._good += len(data)
        if not header:
            self.rows += 1
        return True

    def close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:
                os.close(fd)
            except OSError:
                pass


def _monitor_cells(decision: "Optional[MonitorDecision]") -> list[Any]:
    if decision is None or decision.zone is None:
        return ["", "", "", ""]
    free = "" if decision.free_m is None else f"{decision.free_m:.4f}"
    return [decision.zone, f"{decision.scale:.4f}", decision.source, free]


class RunRecorder:
    """Claims its folder when made (before any component is built, so a bad folder is one line
    and nothing has flown); writes it through the run's hooks."""

    def __init__(self, folder: Path, overwrite: bool = False) -> None:
        self.folder = claim_run_folder(folder, overwrite)
        self._steps: Optional[CsvLog] = None
        self._frames: Optional[CsvLog] = None
        self._writer: Optional[MonoNavWriter] = None
        self.record_frames = True
        self.record_views = False
        self.errors: dict[str, str] = {}
        self._recorded: set[int] = set()  # frame indices in the recording

    @hookimpl
    def mononav_run_start(self, run: Run) -> None:
        try:
            self._reserve_summary()
            write_text_atomic(self.folder / "config.yaml", run.config.to_yaml())
            self._steps = CsvLog(self.folder / "steps.csv", STEP_COLUMNS)
            self._frames = CsvLog(self.folder / "frames.csv", FRAME_COLUMNS)
        except OSError as exc:
            raise RecorderError(f"{self.folder}: cannot write the run folder ({_why(exc)})") from None
        out = run.config.output
        recorded = out.keep == "everything"  # output.keep drops the recording at the end: do not write it
        self.record_frames, self.record_views = out.record_frames and recorded, out.record_views and recorded
        if self.record_frames or self.record_views:
            from .datasets.mononav import MonoNavWriter

            self._writer = MonoNavWriter(self.folder / "recording")
            try:
                self._writer.write_intrinsics(run.components.vehicle.camera)
            except OSError as exc:
                self._stop_frames(f"recording/intrinsics.json: {_why(exc)}")

    @hookimpl
    def mononav_frame_processed(self, run: Run, record: FrameRecord) -> None:
        frame = record.observation.frame
        assert frame is not None and self._frames is not None  # a processed frame has one; run_start opened the log
        p = frame.T_world_camera[:3, 3]
        valid = float(np.mean([d.valid.mean() for d in record.depths])) if record.depths else 0.0
        t = record.timings_ms
        self._frames.write([frame.index, f"{frame.timestamp_s:.4f}", *(f"{v:.4f}" for v in p), f"{valid:.4f}",
                            *(f"{t.get(k, 0.0):.3f}" for k in ("retarget_ms", "depth_ms", "integrate_ms"))])
        if self._writer is not None and frame.index not in self._recorded:  # a re-delivered frame is recorded once
            self._recorded.add(frame.index)
            try:
                if self.record_frames:
                    self._writer.write_frame(frame.index, frame.image, frame.T_world_camera, timestamp_s=frame.timestamp_s)
                if self.record_views and record.views:
                    self._writer.write_kinect(frame.index, record.views[0].image, record.depths[0].depth_m,
                                              camera=record.views[0].camera)
            except (OSError, InputError) as exc:
                self._stop_frames(f"frame {frame.index}: {_why(exc) if isinstance(exc, OSError) else exc}")

    @hookimpl
    def mononav_step(self, run: Run, record: StepRecord) -> None:
        s, t, sp = record.state, record.true_state, record.setpoint
        true = [f"{v:.4f}" for v in (*t.position_m, t.yaw_rad)] if t is not None else ["", "", "", ""]
        assert self._steps is not None  # opened by mononav_run_start
        self._steps.write([
            record.step, f"{record.time_s:.4f}", record.replan, *(f"{v:.4f}" for v in (*s.position_m, s.yaw_rad)), *true,
            f"{sp.vx_m_s:.4f}", f"{sp.vy_m_s:.4f}", f"{sp.yaw_rate_rad_s:.4f}", f"{sp.height_m:.4f}", f"{sp.duration_s:.4f}",
            int(record.events.collision), record.events.message, *_monitor_cells(record.monitor),
        ])

    def _stop_frames(self, message: str) -> None:
        """A frame could not be written (the files written so far are complete): stop recording frames."""
        self.errors.setdefault("recording", f"{message}; frames after it were not recorded")
        self._writer = None

    @hookimpl(trylast=True)
    def mononav_run_end(self, run: Run, summary: dict[str, Any]) -> None:
        """Last of the run-end hooks: the typed summary (``run.result``) is written once the flight
        is over, then the map and the picture (each abandoned after a deferred signal's grace
        period), then the summary again with them; ``output.keep`` then removes what is not kept."""
        result = run.result
        assert result is not None  # the loop sets it before the run-end hooks
        with run.signals.critical():
            for log in (self._steps, self._frames):
                if log is not None:
                    log.close()
                    if log.error:
                        self.errors.setdefault(log.path.name, log.error)
            result.run_dir = str(self.folder)
            result.record_errors = dict(self.errors) or None
            self._write_summary(result.to_dict())  # safe before any artifact: a hung or killed save loses nothing
        artifacts, errors = self._artifacts(run, result)
        with run.signals.critical():
            keep = run.config.output.keep
            if keep != "everything":
                removed = self._keep_only(keep)
                if removed:
                    artifacts["removed_by_keep"] = removed
            result.artifacts, result.artifact_errors = artifacts, errors or None
            result.record_errors = dict(self.errors) or None
            self._write_summary(result.to_dict())
        tell_files(self.folder, result, len(self._recorded))  # --log-level info: one line per file

    def _artifacts(self, run: Run, result: RunSummary) -> tuple[dict[str, Any], dict[str, str]]:
        """The map (backend file, PLY, other formats) and top_down.png, as ``output`` asks."""
        from .signals import EndingEscalated

        artifacts: dict[str, Any] = {}
        errors: dict[str, str] = {}
        out, map_ = run.config.output, run.components.map
        jobs: list[tuple[str, Callable[[], Any]]] = []
        if out.save_map and out.keep != "summary":
            jobs += [("map", lambda: str(map_.save(self.folder / "map"))),
                     ("ply", lambda: [str(p) for p in map_.export_ply(self.folder, "map")]),
                     ("map_formats", lambda: [str(p) for p in map_.export_formats(self.folder, "map")] or None)]
        if out.plot and out.keep == "everything":
            jobs.append(("top_down", lambda: self._plot(run, result)))
        for name, job in jobs:
            try:
                with run.signals.abandonable():
                    value = job()
                if value is not None:
                    artifacts[name] = value
            except EndingEscalated as exc:
                errors[name] = f"abandoned after {exc.signal_name} and the {exc.grace_s:g} s grace period"
            except Exception as exc:
                errors[name] = f"{type(exc).__name__}: {exc}"
        return artifacts, errors

    def _plot(self, run: Run, result: RunSummary) -> str:
        from .plotting import plot_run_top_down

        write_with_atomic(self.folder / "top_down.png",
                          lambda tmp: plot_run_top_down(tmp, run, result, self.folder / "steps.csv"))
        return str(self.folder / "top_down.png")

    def _keep_only(self, keep: str) -> list[str]:
        """``output.keep``: remove the step / frame logs and the recording (``summary+map``), and
        the map files too (``summary``); summary.json and config.yaml always stay."""
        targets = [self.folder / n for n in ("steps.csv", "frames.csv", "top_down.png", "recording")]
        if keep == "summary":
            targets.extend(self.folder.glob("map*"))
        removed = []
        for path in targets:
            try:
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                elif path.exists() or path.is_symlink():
                    path.unlink()
                else:
                    continue
                removed.append(path.name)
            except OSError as exc:
                self.errors.setdefault("keep", f"{path.name}: cannot remove ({_why(exc)})")
        return sorted(removed)

    # -- summary.json ----------------------------------------------------------------------------
    def _reserve_summary(self) -> None:
        placeholder = json.dumps({"outcome": "running", "run_dir": str(self.folder)})
        write_text_atomic(self.folder / SUMMARY, placeholder.ljust(SUMMARY_RESERVED_BYTES - 1) + "\n")

    def _write_summary(self, summary: dict[str, Any]) -> None:
        write_summary(self.folder, summary)


def write_summary(folder: str | os.PathLike[str], summary: dict[str, Any]) -> Path:
    """Write ``folder/summary.json`` so it is always valid JSON: temp-then-rename, padded to
    SUMMARY_RESERVED_BYTES; on a full disk it is rewritten in place within the blocks it
    already holds. RecorderError (one line) when neither is possible."""
    text = json.dumps(_finite(summary), indent=2, allow_nan=False, default=_jsonable)
    path = Path(folder) / SUMMARY
    try:
        write_text_atomic(path, text.ljust(SUMMARY_RESERVED_BYTES - 1) + "\n")
        return path
    except OSError as exc:
        first = _why(exc)
    # Disk full: overwrite the reserved file in place (its blocks exist; JSON allows trailing spaces).
    data = text.encode("utf-8")
    size = path.stat().st_size if path.is_file() else 0
    if len(data) >= size:
        raise RecorderError(f"{path}: cannot write the run summary ({first})")
    try:
        with open(path, "r+b", buffering=0) as f:
            f.write(data + b" " * (size - len(data) - 1) + b"\n")
    except OSError as exc:
        raise RecorderError(f"{path}: cannot write the run summary ({first}; then {_why(exc)})") from None
    return path


def _finite(value: Any) -> Any:
    """NaN / inf (strict JSON has neither) become null, at any depth."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _jsonable(value: Any) -> Any:
    """numpy scalars and arrays in a summary (a plugin's stats) as plain JSON values."""
    if isinstance(value, np.generic):
        return _finite(value.item())
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"summary value of type {type(value).__name__} is not JSON")
