"""Opening a recording stream: the file sink, the live sink of the mode, the blueprint."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from mononav_core.errors import ConfigError

from .settings import DEFAULT_CONNECT_URL


def open_stream(params, mode: str, rrd_path: Optional[Path], views: int, recording_id: Optional[str] = None,
                who: str = "viewer (rerun)", eye=None):
    """A RecordingStream writing ``rrd_path`` (when given) and, for spawn / serve / connect, a
    second sink; the saved blueprint goes to both. Returns (stream or None, served URL or None).
    A viewer that cannot be started or reached is one ConfigError line naming the mode."""
    import rerun as rr

    from .blueprint import flight_blueprint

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
            web_port = int(params.address) if params.address else 9090
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=server.uri)
            served = f"http://localhost:{web_port}/?url={server.uri}"
    except Exception as exc:  # no viewer binary, a port in use, a bad URL: say which mode failed
        raise ConfigError(f"{who}: mode {mode!r} failed: {type(exc).__name__}: {exc}") from None
    if not sinks:
        return None, None
    rec.set_sinks(*sinks, default_blueprint=flight_blueprint(views, eye))
    return rec, served


def finish_stream(rec, mode: str, disconnect: bool = True) -> Optional[str]:
    """Flush (bounded) and, except for ``serve``, close the stream: the file gets its footer.
    A live sink that never connected makes Rerun's flush raise; that costs the live view only,
    so it is reported (returned and logged) and the file is still closed."""
    import logging

    from .settings import FLUSH_TIMEOUT_S

    problem = None
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except RuntimeError as exc:
        problem = f"viewer (rerun): the live {mode} stream failed ({exc}); the file is still written"
        logging.getLogger("mononav_core.viewer").warning(problem)
    if disconnect and mode != "serve":
        rec.disconnect()
    return problem
