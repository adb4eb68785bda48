"""The ``rerun`` viewer (entry point ``mononav.viewers: rerun``): one instance per run.

The runner builds it from the config's ``viewer:`` section (or ``--viewer rerun[:MODE]``),
registers it with the run's plugin manager and closes it after the run. Without the section
it is never imported, so a run without a viewer pays nothing for it.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

from mononav_core.hooks import hookimpl
from mononav_core.interfaces import Viewer

from .settings import RerunParams, resolve_mode

log = logging.getLogger("mononav_core.viewer")


def world_mesh(vehicle):
    """The simulator's true world from its public ``world.vertices_m`` / ``world.triangles``
    (None, None for vehicles without one)."""
    world = getattr(vehicle, "world", None)
    v, t = getattr(world, "vertices_m", None), getattr(world, "triangles", None)
    return (v, t) if v is not None and t is not None else (None, None)


def _recovery_log(run) -> list:
    """The recoveries tried so far ({recovery, stop_code, time_s[, rejected]}), from the run's
    recovery policy (older runs: ``run.recovery_log``)."""
    log = getattr(getattr(run, "recovery", None), "log", None)
    return list(log if log is not None else getattr(run, "recovery_log", []))


class RerunViewer(Viewer[RerunParams]):
    """Every stage of the pipeline on the ``sim_time`` and ``frame`` timelines (see
    :mod:`mononav_rerun.entities` for the entity paths and docs/viewer.md for the panels)."""

    Params = RerunParams

    def __init__(self, params: Optional[RerunParams] = None, context=None):
        super().__init__(params, context)
        self.mode = resolve_mode(self.params)
        out = self.context.output_dir
        self.path: Optional[Path] = Path(out) / self.params.file_name if out is not None else None
        self.stream = None  # stream.Stream, from the run start
        self.rec = None
        self.logger = None
        self._recoveries_seen = 0
        self._flushed = False
        self._start_m = None

    @classmethod
    def combination_test_params(cls):
        return {"mode": "save"}

    @property
    def served(self) -> Optional[str]:
        return self.stream.served if self.stream is not None else None

    # -- hooks -------------------------------------------------------------------------------
    # trylast: after the recorder has written config.yaml, so that a viewer failing here never
    # leaves a run folder without its config (the vehicle has not started yet either way).
    @hookimpl(trylast=True)
    def mononav_run_start(self, run):
        if self.path is None and self.mode == "save":
            log.warning("viewer rerun: mode save, but this run writes no folder: nothing is recorded")
            return
        from .logger import FlightLogger
        from .stream import open_stream

        from .blueprint import eye_for

        views = len(run.pipeline.retargeter.tables)
        # Not started yet: the simulator's world says where it will start (others: the origin).
        start_xy = getattr(getattr(run.components.vehicle, "world", None), "start_xy_m", None)
        start = (float(start_xy[0]), float(start_xy[1]), 0.0) if start_xy is not None else None
        self.stream = open_stream(self.params, self.mode, self.path, views,
                                  recording_id=Path(run.output_dir).name if run.output_dir else None,
                                  eye=eye_for(start, run.goal_world_m))
        self.rec = self.stream.rec
        if self.rec is None:
            return
        self.logger = FlightLogger(self.rec, self.params)
        from mononav_core.episode.provenance import provenance

        self.logger.provenance(provenance(run.config))  # the block summary.json gets, at the start
        self.logger.at(0.0, 0)
        vertices, triangles = world_mesh(run.components.vehicle)
        self.logger.world(run.goal_world_m, vertices, triangles)
        names = ", ".join(f"{k} {v}" for k, v in run.components.names.items())
        self.logger.event(f"run started ({names}; viewer mode {self.mode})")
        if self.stream.problem:
            self.logger.event(self.stream.problem, "WARN")
        if self.served:
            until = "until Ctrl-C after the run" if self.params.keep_serving else "while this run lasts"
            print(f"mononav: web viewer at {self.served} ({until})", flush=True)

    @hookimpl
    def mononav_frame_processed(self, run, record):
        lg = self.logger
        if lg is None:
            return
        frame = record.observation.frame
        lg.at(record.observation.state.time_s, frame.index)
        lg.fisheye(frame.image)
        for i, (view, depth) in enumerate(zip(record.views, record.depths)):
            lg.view(i, view.image, depth.depth_m, view.camera, view.T_world_camera)
        lg.timings({k: v for k, v in record.timings_ms.items() if k != "ground_truth_ms"})

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        lg = self.logger
        if lg is None:
            return
        from mononav_core.types import Stop

        from .logger import plan_clearances

        lg.at(state.time_s)
        required = float(run.components.planner.required_clearance_m)
        recoveries = _recovery_log(run)
        if len(recoveries) > self._recoveries_seen:  # the loop logs a recovery just before its plan
            entry = recoveries[-1]
            self._recoveries_seen = len(recoveries)
            lg.event(f"recovery {entry['recovery']} after stop [{entry['stop_code']}]"
                     + (f" rejected: {entry['rejected']}" if entry.get("rejected") else ""), "WARN")
        else:
            samples = getattr(run.timer, "samples_ms", {}).get("plan_ms")
            if samples:
                lg.timings({"plan_ms": samples[-1]})
        clearance = plan_clearances(result, run.components.map)
        if isinstance(result, Stop):
            lg.event(f"replan {run.replans}: planner stop [{result.code.value}] {result.reason}", "WARN")
            lg.candidates(result.candidates, result.feasible, None, clearance, required)
        else:
            chosen = result.info.get("chosen_clearance_m") if isinstance(result.info, dict) else None
            if chosen is None and clearance is not None and result.chosen_index is not None:
                chosen = float(clearance[result.chosen_index])
            lg.candidates(result.candidates, result.feasible, result.path_world_m, clearance, required, chosen)
        if lg.map_due():
            lg.map_snapshot(run.components.map, state.height_m)

    @hookimpl
    def mononav_step(self, run, record):
        lg = self.logger
        if lg is None:
            return
        from mononav_core.metrics import progress_to_goal

        lg.at(record.time_s)
        true = record.true_state.position_m if record.true_state is not None else None
        if record.phase in ("hover", "land"):
            lg.event(f"{record.phase} (safe ending)")
            return
        lg.vehicle(record.state.T_world_body, true)
        here = true if true is not None else record.state.position_m
        if self._start_m is None:
            self._start_m = run.path_true[0] if (true is not None and run.path_true) else run.path_estimated[0]
        if run.goal_world_m is not None:
            lg.progress(progress_to_goal(self._start_m, here, run.goal_world_m))

    @hookimpl
    def mononav_run_end(self, run, summary):
        lg = self.logger
        if lg is None:
            return
        lg.at(summary.get("sim_time_s") or summary.get("flight_time_s"))
        if self.params.max_map_points > 0:  # the final map, whatever the period
            try:
                height = float(run.path_estimated[-1][2]) if run.path_estimated else 0.0
                lg.map_snapshot(run.components.map, height)
            except Exception as exc:  # a map that fails here must not cost the recording
                lg.event(f"final map snapshot failed: {type(exc).__name__}: {exc}", "WARN")
        lg.outcome(summary)
        from .stream import end_stream, finish_stream

        if self.mode == "serve":  # the web viewer may still be served after the run: ended in close()
            finish_stream(self.rec, self.mode, disconnect=False)
            self._flushed = True  # close() need not flush (and warn) again
            return
        # The file is ended and named here, before the run's summary is written: a recording
        # that could not be written whole (a full disk) is this hook's failure (24 N5), in
        # hook_errors and the exit status, and nothing torn is left under its name.
        self._flushed = True
        self.logger = None
        from mononav_core.errors import PluginFailure

        from .stream import RecordingNotWritten

        try:
            end_stream(self.stream)
        except RecordingNotWritten as exc:
            raise PluginFailure(f"viewer (rerun): {exc}", kind="hook", name="viewer-rerun") from None

    def close(self) -> None:
        """Ends the file (its footer), the live stream and a ``serve`` child; with
        ``keep_serving`` the web viewer stays up until Ctrl-C first."""
        from .stream import RecordingNotWritten, close_stream, finish_stream, wait_for_ctrl_c

        stream, self.logger = self.stream, None
        if stream is None:
            return
        self.stream = self.rec = None
        try:
            if stream.rec is not None and not self._flushed and not stream.ended:
                finish_stream(stream.rec, self.mode, disconnect=False)
            if stream.served and self.params.keep_serving:
                wait_for_ctrl_c(f"mononav: the run has ended; web viewer still at {stream.served} (Ctrl-C to stop)")
        finally:
            try:
                close_stream(stream)  # the file named only if whole
            except RecordingNotWritten as exc:
                log.warning("viewer (rerun): %s", exc)
