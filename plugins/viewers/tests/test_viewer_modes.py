"""The viewer's live modes as a user meets them (issue 26 item 2, issue 24 N19 N28 N29).

A fake ``rerun`` executable, first on PATH, records each start (its arguments and process
group) and then runs the real Rerun CLI headless: ``spawn`` gets a gRPC server on the asked
port instead of a window, ``--serve-web`` runs as asked. So a spawn that never happens, a
serve bound to every interface, or a process left behind is seen in the record.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mononav_core.cli import main
from mononav_rerun.processes import _group_members, port_open, stop
from mononav_rerun.readback import verify
from mononav_rerun.settings import RerunParams

REPO = Path(__file__).resolve().parents[3]
DEFAULT = REPO / "configs" / "default.yaml"

FAKE = '''#!{python}
import json, os, sys
args = sys.argv[1:]
with open({log!r}, "a") as f:
    f.write(json.dumps({{"argv": args, "pgid": os.getpgid(0), "pid": os.getpid()}}) + "\\n")
if args == ["--version"]:
    print("rerun-cli {version}")
    sys.exit(0)
if "--serve-web" in args:
    real = args
else:  # a native viewer: a headless gRPC server on its port stands in for the window
    port = next(a.split("=", 1)[1] for a in args if a.startswith("--port="))
    real = ["--serve-grpc", "--bind", "127.0.0.1", "--port", port]
# Like the console script `rerun`: a Python wrapper that starts the real binary as its child.
os.execv(sys.executable, [sys.executable, "-m", "rerun_cli", *real])
'''


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakeRerun:
    def __init__(self, folder: Path):
        import rerun

        self.log = folder / "rerun-starts.jsonl"
        exe = folder / "rerun"
        exe.write_text(FAKE.format(python=sys.executable, log=str(self.log), version=rerun.__version__))
        exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
        self.folder = folder

    def starts(self) -> list[dict]:
        if not self.log.is_file():
            return []
        return [json.loads(line) for line in self.log.read_text().splitlines() if line.strip()]

    def viewer_starts(self) -> list[list[str]]:
        return [s["argv"] for s in self.starts() if s["argv"] != ["--version"]]

    def _own_groups(self) -> list[dict]:
        """Starts that lead a process group of their own (not ``rerun --version``, run inside
        the caller's group, which is this test's)."""
        mine = os.getpgid(0)
        return [s for s in self.starts() if s["argv"] != ["--version"] and s["pgid"] != mine]

    def left_running(self) -> list[int]:
        return [pid for s in self._own_groups() for pid in _group_members(s["pgid"])]

    def kill_all(self) -> None:
        for s in self._own_groups():
            for _ in range(50):
                if not _group_members(s["pgid"]):
                    break
                try:
                    os.killpg(s["pgid"], signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    break
                time.sleep(0.05)


@pytest.fixture
def fake_rerun(tmp_path, monkeypatch):
    folder = tmp_path / "bin"
    folder.mkdir()
    fake = FakeRerun(folder)
    monkeypatch.setenv("PATH", f"{folder}{os.pathsep}{os.environ.get('PATH', '')}")
    yield fake
    fake.kill_all()  # a spawned viewer is detached on purpose: end it here


def _fly_a_second(tmp_path, viewer: dict, name="run"):
    from mononav_core.config import load_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    registry = PluginRegistry()
    config = load_config(DEFAULT, registry, ["run.max_time_s=1", "output.progress=off", "output.record_frames=false",
                                             "viewer=" + json.dumps(viewer)])
    out = tmp_path / name
    summary, _ = execute_run(config, registry, out)
    return summary, out


# -- spawn ---------------------------------------------------------------------------------------
def test_spawn_starts_rerun_from_path_with_the_viewer_port_and_streams_to_it(fake_rerun, tmp_path, monkeypatch):
    from mononav_rerun.logger import FlightLogger
    from mononav_rerun.stream import close_stream, finish_stream, open_stream

    monkeypatch.setenv("DISPLAY", ":99")
    port = _free_port()
    params = RerunParams(mode="spawn", address=str(port))
    stream = open_stream(params, "spawn", tmp_path / "flight.rrd", views=1)
    starts = fake_rerun.viewer_starts()
    assert len(starts) == 1, f"rerun was not started (the spawn was ignored): {fake_rerun.starts()}"
    assert f"--port={port}" in starts[0] and "--hide-welcome-screen" in starts[0]
    assert stream.live and stream.problem is None and port_open("127.0.0.1", port)
    FlightLogger(stream.rec, params).event("spawned")
    assert finish_stream(stream.rec, "spawn") is None  # the spawned viewer took the data
    close_stream(stream)
    verify(tmp_path / "flight.rrd")


@pytest.mark.slow
def test_a_run_with_viewer_spawn_starts_the_viewer(fake_rerun, tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":99")
    port = _free_port()
    summary, out = _fly_a_second(tmp_path, {"type": "rerun", "mode": "spawn", "address": str(port)})
    assert summary["outcome"] != "error", summary.get("error")
    assert [a for a in fake_rerun.viewer_starts() if f"--port={port}" in a], fake_rerun.starts()
    verify(out / "flight.rrd")


def test_spawn_without_a_display_is_one_line_and_the_file_is_still_written(fake_rerun, tmp_path, monkeypatch, caplog, capfd):
    from mononav_rerun.stream import close_stream, open_stream

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    stream = open_stream(RerunParams(mode="spawn"), "spawn", tmp_path / "flight.rrd", views=1)
    close_stream(stream)
    assert fake_rerun.viewer_starts() == []
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "no display" in warnings[0] and "still written" in warnings[0]
    verify(tmp_path / "flight.rrd")


# -- connect -------------------------------------------------------------------------------------
def test_connect_with_no_viewer_is_one_line_and_no_rerun_noise(tmp_path, caplog, capfd):
    """N28: before, Rerun's gRPC client retried for the whole flight and printed 5-8 lines."""
    from mononav_rerun.logger import FlightLogger
    from mononav_rerun.stream import close_stream, finish_stream, open_stream

    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    params = RerunParams(mode="connect", address=url)
    stream = open_stream(params, "connect", tmp_path / "flight.rrd", views=1)
    FlightLogger(stream.rec, params).event("flying without the viewer")
    finish_stream(stream.rec, "connect")
    close_stream(stream)
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and f"no viewer at {url}" in warnings[0], warnings
    # Our own line may reach stderr too (when an earlier test installed the CLI's log handler).
    native = [line for line in capfd.readouterr().err.splitlines() if line.strip() and not line.startswith("mononav:")]
    assert native == [], f"Rerun's own warnings leaked: {native}"
    verify(tmp_path / "flight.rrd")


@pytest.mark.slow
def test_mononav_run_connect_with_no_viewer_prints_one_line_and_flies(tmp_path):
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    out = tmp_path / "run"
    env = dict(os.environ, CI="1")
    done = subprocess.run([sys.executable, "-m", "mononav_core", "run", str(DEFAULT), "--output", str(out),
                           "--set", "run.max_time_s=1", "--set", "output.progress=off",
                           "--set", "viewer=" + json.dumps({"type": "rerun", "mode": "connect", "address": url})],
                          capture_output=True, text=True, timeout=300, env=env, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    err = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and f"no viewer at {url}" in err[0], err
    assert (out / "config.yaml").is_file() and (out / "summary.json").is_file()
    verify(out / "flight.rrd")


# -- serve ---------------------------------------------------------------------------------------
def test_serve_binds_localhost_and_leaves_nothing_running(fake_rerun, tmp_path):
    import urllib.request

    from mononav_rerun.logger import FlightLogger
    from mononav_rerun.stream import close_stream, finish_stream, open_stream

    web_port = _free_port()
    params = RerunParams(mode="serve", address=str(web_port))
    stream = open_stream(params, "serve", tmp_path / "flight.rrd", views=1)
    try:
        assert stream.live and stream.served.startswith(f"http://localhost:{web_port}/?url=rerun+http://localhost:")
        (argv,) = fake_rerun.viewer_starts()
        assert argv[:3] == ["--serve-web", "--bind", "127.0.0.1"] and argv[argv.index("--web-viewer-port") + 1] == str(web_port)
        assert b"<html" in urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10).read().lower()
        FlightLogger(stream.rec, params).event("served")
        assert finish_stream(stream.rec, "serve") is None
    finally:
        close_stream(stream)
    assert fake_rerun.left_running() == [] and not port_open("127.0.0.1", web_port)
    verify(tmp_path / "flight.rrd")


def test_serve_with_keep_serving_stays_up_after_the_run_until_ctrl_c(fake_rerun, tmp_path):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # The test sends SIGINT to its own process; an xdist worker sometimes dies of it (2 of 3
        # full runs on 2026-12-22). It passes in one process: python -m pytest THIS_FILE -k keep_serving
        pytest.skip("sends SIGINT to its own process: run without -n (pytest-xdist workers can die of it)")
    from mononav_core.interfaces import Context
    from mononav_rerun.stream import open_stream
    from mononav_rerun.viewer import RerunViewer

    web_port = _free_port()
    params = RerunParams(mode="serve", address=str(web_port), keep_serving=True)
    viewer = RerunViewer(params, Context(seed=0, output_dir=tmp_path))
    viewer.stream = open_stream(params, "serve", tmp_path / "flight.rrd", views=1)
    seen = {}
    closed = threading.Event()

    def user():  # once close() waits for Ctrl-C: is the page still served? then press Ctrl-C
        # Ctrl-C only once close() has installed its handler (never before: on a loaded machine
        # that would interrupt the test process itself); if close() returns without waiting, stop.
        while not closed.is_set():
            if getattr(signal.getsignal(signal.SIGINT), "__name__", "") == "stop_waiting":
                seen["up_while_waiting"] = port_open("127.0.0.1", web_port)
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.05)

    thread = threading.Thread(target=user, daemon=True)
    thread.start()
    before = signal.getsignal(signal.SIGINT)
    try:
        viewer.close()  # the run has ended: waits for Ctrl-C, then ends the server
    finally:
        closed.set()
    thread.join(10)
    assert seen == {"up_while_waiting": True}
    assert signal.getsignal(signal.SIGINT) is before
    assert fake_rerun.left_running() == [] and not port_open("127.0.0.1", web_port)
    verify(tmp_path / "flight.rrd")


def test_serve_port_out_of_range_is_one_line_naming_the_argument(tmp_path, capsys):
    from mononav_core.config import load_config
    from mononav_core.errors import ConfigError
    from mononav_core.plugins import PluginRegistry

    with pytest.raises(ConfigError, match=r"viewer: address: .*1-65535.*'99999'"):
        load_config(DEFAULT, PluginRegistry(), ['viewer={type: rerun, mode: serve, address: "99999"}'])
    run = _fake_run_folder(tmp_path / "run")
    assert main(["view", str(run), "--rebuild", "--mode", "serve", "--address", "99999"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mononav: error: --address: ") and "1-65535" in err[0], err


# -- a viewer failing at start --------------------------------------------------------------------
def test_a_viewer_failing_at_start_leaves_a_complete_run_folder(tmp_path, monkeypatch):
    import mononav_rerun.stream as stream_module

    def broken(*args, **kwargs):
        raise RuntimeError("the viewer broke")

    monkeypatch.setattr(stream_module, "open_stream", broken)
    summary, out = _fly_a_second(tmp_path, {"type": "rerun", "mode": "save"})
    assert summary["outcome"] == "error" and "the viewer broke" in summary["error"]
    assert (out / "config.yaml").is_file() and (out / "summary.json").is_file()


# -- the screenshot helper -----------------------------------------------------------------------
def test_the_screenshot_web_viewer_leaves_no_rerun_process_behind(fake_rerun, tmp_path):
    from mononav_rerun.screenshot import web_viewer

    with web_viewer(dict(os.environ)) as web_port:
        assert port_open("127.0.0.1", web_port)
        (argv,) = fake_rerun.viewer_starts()
        assert argv[:3] == ["--serve-web", "--bind", "127.0.0.1"]
        assert len(fake_rerun.left_running()) >= 2  # the wrapper and the real binary
    assert fake_rerun.left_running() == []


def test_stopping_a_wrapper_ends_the_process_it_started(tmp_path):
    from mononav_rerun.processes import start

    child = tmp_path / "child.pid"
    wrapper = start([sys.executable, "-c", "import subprocess, sys; subprocess.call([sys.executable, '-c', "
                     f"\"import os, time; open({str(child)!r}, 'w').write(str(os.getpid())); time.sleep(120)\"])"])
    for _ in range(400):
        if child.is_file() and child.read_text():
            break
        time.sleep(0.05)
    grandchild = int(child.read_text())
    stop(wrapper)
    assert grandchild not in _group_members(wrapper.pid) and _group_members(wrapper.pid) == []


# -- mononav view: N19, N29 -----------------------------------------------------------------------
def _fake_run_folder(folder: Path) -> Path:
    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text("seed: 0\n")
    (folder / "steps.csv").write_text("step,time_s,x_m,y_m,z_m,yaw_rad\n0,0.0,0,0,1,0\n1,0.5,0.2,0,1,0\n")
    return folder


@pytest.mark.parametrize("content", [b"not a recording at all\n" * 20, b"RRF2" + b"\x00garbage" * 50])
def test_view_on_a_garbage_rrd_is_one_line_and_exit_2(tmp_path, capsys, content):
    bad = tmp_path / "flight.rrd"
    bad.write_bytes(content)
    assert main(["view", str(bad), "--mode", "save"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable Rerun recording" in err[0], err
    run = _fake_run_folder(tmp_path / "run")
    (run / "flight.rrd").write_bytes(content)  # the run's own recording, damaged
    assert main(["view", str(run), "--mode", "save"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a readable Rerun recording" in err[0] and "--rebuild" in err[0], err


def test_view_on_a_good_rrd_says_so(tmp_path, capsys):
    run = _fake_run_folder(tmp_path / "run")
    assert main(["view", str(run), "--mode", "save", "--output", str(tmp_path / "ok.rrd")]) == 0
    capsys.readouterr()
    assert main(["view", str(tmp_path / "ok.rrd"), "--mode", "save"]) == 0
    assert "a readable Rerun recording" in capsys.readouterr().out


@pytest.mark.parametrize("where, words", [
    ("folder", "is a folder"),
    ("missing", "does not exist"),
    ("proc", "cannot write"),
])
def test_view_output_that_cannot_be_written_is_one_line(tmp_path, capsys, where, words):
    run = _fake_run_folder(tmp_path / "run")
    out = {"folder": tmp_path, "missing": tmp_path / "nowhere" / "x.rrd", "proc": Path("/proc/x.rrd")}[where]
    if where == "proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc here (a folder nobody, root included, can create files in)")
    assert main(["view", str(run), "--mode", "save", "--output", str(out), "--overwrite"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mononav: error: --output ") and words in err[0], err
