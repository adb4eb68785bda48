"""Opening a recording stream: the file sink, the live sink of the mode, the blueprint.

Each live mode is checked before anything flies, and a live viewer that cannot be had is ONE
warning line; the stream then goes on with the file only (the run is not stopped for a view):

- ``spawn``: needs a display; ``rerun.spawn`` (with *this* recording: without it Rerun's
  ``spawn()`` is a no-op when no global recording exists) starts ``rerun`` from PATH unless a
  viewer already listens on the port; the port must then accept connections.
- ``connect``: something must accept connections at the URL's host and port (Rerun's gRPC sink
  connects lazily and would otherwise retry, warn and drop the data for the whole flight).
- ``serve``: a ``rerun --serve-web --bind HOST`` child (HOST 127.0.0.1 unless the address names
  another) hosts the web page and the gRPC server the page's viewer reads; the SDK's own web
  server binds every interface and cannot be told otherwise. The child's process group is ended
  with the stream (:func:`close_stream`).

The file (issue 24 N5): Rerun's file sink writes a hidden temporary name beside the ``.rrd``
(:class:`mononav_core.atomic.AtomicFile`); once the stream has ended, the file is renamed to its
name only when it ends in Rerun's footer, else it is removed and :class:`RecordingNotWritten`
says why in one line (a full disk). Ending a stream is bounded in time: on a full disk Rerun's
``disconnect()`` never returns (rerun-sdk 0.46; its flush times out), and its exit handler would
then hang the process, so a stream that does not end within ``FLUSH_TIMEOUT_S`` is left to a
daemon thread and Rerun's exit handler is unregistered.
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from .settings import DEFAULT_CONNECT_URL, DEFAULT_VIEWER_PORT, connect_host_port, has_display, serve_address

log = logging.getLogger("mononav_core.viewer")

SPAWN_WAIT_S = 15.0  # a viewer spawned on a busy machine: time to listen
SERVE_WAIT_S = 30.0  # the serve child: both its ports listening
CONNECT_CHECK_S = 2.0  # connect: the TCP check of the viewer's address


RRD_FOOTER = b"RRF2FOOT"  # how a complete .rrd ends (rerun-sdk 0.46: b"RRF2FOOT" + a 4-byte version)


from mononav_core.errors import MonoNavError  # noqa: E402


class RecordingNotWritten(MonoNavError):
    """The ``.rrd`` could not be written whole (nothing is left under its name); the message is
    one line naming the file and why; exit status 1."""

    exit_code = 1


class ViewerUnavailable(Exception):
    """The mode's live viewer cannot be started or reached (the message is the one line)."""


@dataclass
class Stream:
    """A recording stream and what its mode started."""

    rec: object
    mode: str
    served: Optional[str] = None  # serve: the URL to open
    server: Optional[object] = None  # serve: the rerun child (a Popen)
    live: bool = False  # a live sink is attached
    problem: Optional[str] = None  # why the mode's live view is missing
    file: Optional[object] = None  # the .rrd being written (mononav_core.atomic.AtomicFile)
    ended: bool = False  # flushed and disconnected (the file closed)


def _spawn(rec, port: int, who: str):
    import rerun as rr

    from .processes import port_open, wait_for_port

    if not has_display():
        raise ViewerUnavailable(f"{who}: mode 'spawn': no display (DISPLAY and WAYLAND_DISPLAY are unset), the "
                                "native viewer cannot open; use mode serve for a browser")
    if not port_open("127.0.0.1", port, timeout_s=0.5):  # else a viewer already listens there: use it
        try:
            rr.spawn(port=port, connect=False, hide_welcome_screen=True, recording=rec)
        except Exception as exc:  # no `rerun` on PATH, a failed start
            raise ViewerUnavailable(f"{who}: mode 'spawn': the viewer did not start "
                                    f"({type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''})") from None
        if not wait_for_port("127.0.0.1", port, SPAWN_WAIT_S):
            raise ViewerUnavailable(f"{who}: mode 'spawn': the viewer started by `rerun` did not listen on port "
                                    f"{port} within {SPAWN_WAIT_S:g} s")
    return rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy")


def _connect(address: Optional[str], who: str):
    import rerun as rr

    from .processes import port_open

    url = address or DEFAULT_CONNECT_URL
    host, port = connect_host_port(url)
    if not port_open(host, port, timeout_s=CONNECT_CHECK_S):
        raise ViewerUnavailable(f"{who}: mode 'connect': no viewer at {url} (start one with `rerun`, or set "
                                "viewer.address / --address)")
    return rr.GrpcSink(url)


def _serve(address: Optional[str], who: str):
    """(gRPC sink to the child, the URL to open, the child)."""
    import rerun as rr

    from .processes import free_port, port_free, rerun_command, start, stop, wait_for_port

    host, web_port, given = serve_address(address)
    if not port_free(host, web_port):
        if given:
            raise ViewerUnavailable(f"{who}: mode 'serve': port {web_port} on {host} is in use (viewer.address / "
                                    "--address: choose another)")
        web_port = free_port(host)
    grpc_port = DEFAULT_VIEWER_PORT if port_free(host, DEFAULT_VIEWER_PORT) else free_port(host)
    local = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host  # where this process reaches the child
    errors = tempfile.TemporaryFile()
    proc = start([*rerun_command(), "--serve-web", "--bind", host, "--port", str(grpc_port),
                  "--web-viewer-port", str(web_port)], env=dict(os.environ), stderr=errors)
    try:
        ok = wait_for_port(local, grpc_port, SERVE_WAIT_S, proc) and wait_for_port(local, web_port, SERVE_WAIT_S, proc)
        if not ok:
            errors.seek(0)
            last = [line for line in errors.read().decode("utf-8", "replace").splitlines() if line.strip()]
            why = f"exited ({last[-1].strip()[-200:]})" if proc.poll() is not None and last else (
                "exited" if proc.poll() is not None else f"did not listen within {SERVE_WAIT_S:g} s")
            stop(proc)
            raise ViewerUnavailable(f"{who}: mode 'serve': `rerun --serve-web` {why}")
    finally:
        errors.close()
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else ("localhost" if local == "127.0.0.1" else host)
    url = f"http://{shown}:{web_port}/?url=rerun+http://{shown}:{grpc_port}/proxy"
    return rr.GrpcSink(f"rerun+http://{local}:{grpc_port}/proxy"), url, proc


def open_stream(params, mode: str, rrd_path: Optional[Path], views: int, recording_id: Optional[str] = None,
                who: str = "viewer (rerun)", eye=None) -> Stream:
    """A :class:`Stream` writing ``rrd_path`` (when given) and, for spawn / serve / connect, a
    live sink; the saved blueprint goes to both. Its ``rec`` is None when there is nothing to
    write to (no file, no live viewer)."""
    import rerun as rr

    from .blueprint import flight_blueprint

    from mononav_core.atomic import AtomicFile

    rec = rr.RecordingStream("mononav", recording_id=recording_id, send_properties=False)
    file = AtomicFile(rrd_path) if rrd_path is not None else None
    if file is not None:
        file.discard()  # a temporary file left by an earlier process of this pid
        file.done = False
    sinks = [rr.FileSink(str(file.tmp))] if file is not None else []
    stream = Stream(rec, mode, file=file)
    try:
        if mode == "spawn":
            sinks.append(_spawn(rec, int(params.address or DEFAULT_VIEWER_PORT), who))
        elif mode == "connect":
            sinks.append(_connect(params.address, who))
        elif mode == "serve":
            sink, stream.served, stream.server = _serve(params.address, who)
            sinks.append(sink)
        stream.live = mode in ("spawn", "connect", "serve")
    except ViewerUnavailable as exc:
        kept = f"{rrd_path} is still written" if rrd_path is not None else "nothing is recorded"
        stream.problem = f"{exc}; going on without the live view ({kept})"
        log.warning(stream.problem)
    if not sinks:
        stream.rec = None
        stream.ended = True
        return stream
    rec.set_sinks(*sinks, default_blueprint=flight_blueprint(views, eye))
    return stream


def finish_stream(rec, mode: str, disconnect: bool = True) -> Optional[str]:
    """Flush (bounded) and, except for ``serve``, close the stream: the file gets its footer.
    A live sink that stopped listening makes Rerun's flush raise; that costs the live view only,
    so it is reported (returned and logged) and the file is still closed."""
    from .settings import FLUSH_TIMEOUT_S

    problem = None
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except RuntimeError as exc:
        problem = f"viewer (rerun): the live {mode} stream failed ({exc}); the file is still written"
        log.warning(problem)
    if disconnect and mode != "serve":
        rec.disconnect()
    return problem


def _rrd_incomplete(path: Path) -> Optional[str]:
    size = path.stat().st_size
    with open(path, "rb") as f:
        f.seek(max(0, size - 12))
        tail = f.read()
    return None if RRD_FOOTER in tail else f"no Rerun footer after {size} bytes"


def _ended_in_time(rec, timeout_s: float) -> tuple[bool, Optional[str]]:
    """Flush and disconnect ``rec`` within ``timeout_s``: (ended, the flush's error or None)."""
    import threading

    result: dict = {}

    def end():
        try:
            rec.flush(timeout_sec=timeout_s)
        except RuntimeError as exc:
            result["flush"] = str(exc)
        try:
            rec.disconnect()
        except RuntimeError as exc:
            result.setdefault("flush", str(exc))

    thread = threading.Thread(target=end, name="rerun-end", daemon=True)
    thread.start()
    thread.join(timeout_s + 2.0)
    if thread.is_alive():
        import rerun as rr

        rr.unregister_shutdown()  # it would wait for the same stuck writer at exit
        return False, result.get("flush") or "the file writer did not answer"
    return True, result.get("flush")


def end_stream(stream: Optional[Stream]) -> Optional[str]:
    """End the stream's sinks (bounded) and give its ``.rrd`` its name if it is whole.
    Returns a problem of the live sink only (one line, logged); raises
    :class:`RecordingNotWritten` when the file is not whole (it is removed)."""
    from .settings import FLUSH_TIMEOUT_S

    if stream is None or stream.ended:
        return None
    stream.ended = True
    ended, why = (True, None) if stream.rec is None else _ended_in_time(stream.rec, FLUSH_TIMEOUT_S)
    file = stream.file
    if file is None or file.done:
        if why:
            problem = f"viewer (rerun): the live {stream.mode} stream failed ({why})"
            log.warning(problem)
            return problem
        return None
    reason = None
    if not ended:
        reason = f"Rerun's writer did not finish within {FLUSH_TIMEOUT_S:g} s: {why}"
    else:
        try:
            reason = _rrd_incomplete(file.tmp) if file.tmp.exists() else "Rerun wrote no file"
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
    if reason is None:
        try:
            file.commit()
        except OSError as exc:
            raise RecordingNotWritten(f"{file.path}: cannot write the recording "
                                                 f"({exc.strerror or exc}); nothing is kept under its name") from None
    else:
        if _disk_full(file.path.parent):  # asked before the temporary file goes and frees its room
            reason = f"No space left on device; {reason}"
        file.discard()
        raise RecordingNotWritten(f"{file.path}: the recording could not be written whole ({reason}); "
                                        "nothing is kept under its name")
    if why and stream.live:
        problem = f"viewer (rerun): the live {stream.mode} stream failed ({why}); the file is still written"
        log.warning(problem)
        return problem
    return None


def _disk_full(folder: Path) -> bool:
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 1024 * 1024


def close_stream(stream: Optional[Stream]) -> None:
    """The end of a stream: the file's footer (and its name, :func:`end_stream`), the live sink
    closed, a serve child ended. Raises :class:`RecordingNotWritten` as ``end_stream`` does."""
    if stream is None:
        return
    from .processes import stop

    try:
        end_stream(stream)
    finally:
        stop(stream.server)
        stream.server = None


def wait_for_ctrl_c(message: str) -> None:
    """Print ``message`` and block until Ctrl-C (SIGINT) or SIGTERM; the caller's handlers are
    put back afterwards (the run's signal guard must not count this Ctrl-C as the run's)."""
    import signal
    import sys
    import threading
    import time

    if threading.current_thread() is not threading.main_thread():
        return
    print(message, flush=True)

    def stop_waiting(signum, frame):
        raise KeyboardInterrupt

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None:
            previous[sig] = signal.signal(sig, stop_waiting)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("", file=sys.stderr)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
