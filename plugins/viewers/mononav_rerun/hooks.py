"""The hook plugin (entry point ``mononav.hooks: rerun``).

Loaded for every ``mononav run``; it stays off (each hook returns at once, rerun is never
imported) unless ``MONONAV_VIEWER`` switches it on (see :mod:`.settings`). One object serves
every run of the process: each run's session is kept in a weak map keyed by the run, so two
runs (tests, ``mononav bench`` in process) never share a recording.
"""

from __future__ import annotations

import logging
import weakref
from pathlib import Path
from typing import Optional

from mononav_core.hooks import hookimpl

log = logging.getLogger("mononav_core.viewer")


class _Session:
    """One run's recording: the stream, the logger and what the hooks have seen so far."""

    def __init__(self, rec, logger, mode: str, path: Optional[Path], served: Optional[str]):
        self.rec, self.logger, self.mode, self.path, self.served = rec, logger, mode, path, served
        self.recoveries_seen = 0
        self.start_m = None
        self.true_start_m = None


def open_stream(params, mode: str, rrd_path: Optional[Path], views: int, recording_id: Optional[str] = None):
    """A RecordingStream with the blueprint, writing ``rrd_path`` (when given) and, for the
    live modes, a second sink. Returns (stream, served web-viewer URL or None).
    A viewer that cannot be reached is a one-line ConfigError naming MONONAV_VIEWER's mode."""
    import rerun as rr

    from mononav_core.errors import ConfigError

    from .blueprint import flight_blueprint
    from .settings import DEFAULT_CONNECT_URL, ENV

    rec = rr.RecordingStream("mononav", recording_id=recording_id, send_properties=False)
    sinks = [rr.FileSink(str(rrd_path))] if rrd_path is not None else []
    served = None
    try:
        if mode == "spawn":
            rr.spawn(connect=False, hide_welcome_screen=True)
            sinks.append(rr.GrpcSink(DEFAULT_CONNECT_URL))
        elif mode == "connect":
            sinks.append(rr.GrpcSink(params.address or DEFAULT_CONNECT_URL))
        elif mode == "serve":
            server = rr.GrpcServerSink()
            sinks.append(server)
            web_port = int(params.address) if params.address else None
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=server.uri)
            served = f"http://localhost:{web_port or 9090}/?url={server.uri}"
    except Exception as exc:  # the viewer binary, a port in use, a bad URL: say which mode failed
        raise ConfigError(f"{ENV}: viewer mode {mode!r} failed: {type(exc).__name__}: {exc}") from None
    if not sinks:
        return None, None
    rec.set_sinks(*sinks, default_blueprint=flight_blueprint(views))
    return rec, served


def world_mesh(vehicle):
    """The simulator's true world (public ``world.vertices_m`` / ``world.triangles``), else None."""
    world = getattr(vehicle, "world", None)
    v, t = getattr(world, "vertices_m", None), getattr(world, "triangles", None)
    return (v, t) if v is not None and t is not None else (None, None)


class RerunHooks:
    def __init__(self, environ=None):
        self._environ = environ  # None: os.environ at each run start
        self._sessions: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

    def session(self, run) -> Optional[_Session]:
        return self._sessions.get(run)

    @hookimpl
    def mononav_run_start(self, run):
        import os

        from .settings import resolve_mode, viewer_from_environment

        params = viewer_from_environment(os.environ if self._environ is None else self._environ)
        if params is None:
            return
        mode = resolve_mode(params)
        path = Path(run.output_dir) / params.file_name if run.output_dir is not None else None
        if path is None and mode == "save":
            log.warning("MONONAV_VIEWER=rerun:save but this run writes no folder: nothing recorded")
            return
        views = len(run.pipeline.retargeter.tables)
        rec, served = open_stream(params, mode, path, views, recording_id=Path(run.output_dir).name if run.output_dir else None)
        if rec is None:
            return
        from .logger import FlightLogger

        logger = FlightLogger(rec, params)
        session = _Session(rec, logger, mode, path, served)
        self._sessions[run] = session
        logger.at(0.0, 0)
        vertices, triangles = world_mesh(run.components.vehicle)
        logger.world(run.goal_world_m, vertices, triangles)
        logger.event(f"run started: {run.components.names} (viewer mode {mode})")
        if served:
            print(f"mononav: web viewer at {served} while this process runs", flush=True)

    @hookimpl
    def mononav_frame_processed(self, run, record):
        s = self._sessions.get(run)
        if s is None:
            return
        frame = record.observation.frame
        lg = s.logger
        lg.at(record.observation.state.time_s, frame.index)
        lg.fisheye(frame.image)
        for i, (view, depth) in enumerate(zip(record.views, record.depths)):
            lg.view(i, view.image, depth.depth_m, view.camera, view.T_world_camera)
        lg.timings({k: v for k, v in record.timings_ms.items() if k != "ground_truth_ms"})

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        s = self._sessions.get(run)
        if s is None:
            return
        from mononav_core.types import Stop

        from .logger import plan_clearances

        lg = s.logger
        lg.at(state.time_s)
        planner = run.components.planner
        required = float(planner.required_clearance_m)
        recovery = len(run.recovery_log) > s.recoveries_seen
        if recovery:
            entry = run.recovery_log[-1]
            s.recoveries_seen = len(run.recovery_log)
            lg.event(f"recovery {entry['recovery']} after stop [{entry['stop_code']}]", "WARN")
        else:
            samples = getattr(run.timer, "samples_ms", {}).get("plan_ms")
            if samples:
                lg.timings({"plan_ms": samples[-1]})
        clearance = plan_clearances(result, run.components.map)
        if isinstance(result, Stop):
            lg.event(f"replan {run.replans}: planner stop [{result.code.value}] {result.reason}", "WARN")
            lg.candidates(result.candidates, result.feasible, None, clearance, required)
        else:
            chosen_clearance = result.info.get("chosen_clearance_m") if isinstance(result.info, dict) else None
            if chosen_clearance is None and clearance is not None and result.chosen_index is not None:
                chosen_clearance = float(clearance[result.chosen_index])
            lg.candidates(result.candidates, result.feasible, result.path_world_m, clearance, required, chosen_clearance)
        if lg.map_due():
            lg.map_snapshot(run.components.map, state.height_m)

    @hookimpl
    def mononav_step(self, run, record):
        s = self._sessions.get(run)
        if s is None:
            return
        from mononav_core.metrics import progress_to_goal

        lg = s.logger
        lg.at(record.time_s)
        true = record.true_state.position_m if record.true_state is not None else None
        if record.phase in ("hover", "land"):
            lg.event(f"{record.phase} (safe ending)")
            if true is not None:
                lg.vehicle(record.state.T_world_body if record.state is not None else record.true_state.T_world_body, true)
            return
        lg.vehicle(record.state.T_world_body, true)
        here = true if true is not None else record.state.position_m
        if s.start_m is None:
            s.start_m = run.path_true[0] if (true is not None and run.path_true) else run.path_estimated[0]
        if run.goal_world_m is not None:
            lg.progress(progress_to_goal(s.start_m, here, run.goal_world_m))

    @hookimpl
    def mononav_run_end(self, run, summary):
        s = self._sessions.pop(run, None)
        if s is None:
            return
        s.logger.at(summary.get("sim_time_s") or summary.get("flight_time_s"))
        s.logger.outcome(summary)
        if s.logger.params.max_map_points > 0:  # the final map, whatever the period
            try:
                s.logger.map_snapshot(run.components.map, float(run.path_estimated[-1][2]) if run.path_estimated else 0.4)
            except Exception as exc:  # a closed map must not hide the recording
                s.logger.event(f"final map snapshot failed: {type(exc).__name__}: {exc}", "WARN")
        s.rec.flush()
        if s.mode != "serve":
            s.rec.disconnect()  # ends the file (footer) and the viewer stream

    @hookimpl
    def mononav_add_commands(self, subparsers, registry):
        from .command import add_view_command

        add_view_command(subparsers)


plugin = RerunHooks()
