"""A PNG of the web viewer showing a recording, taken with headless Chromium (for docs and the
screenshot test).

    python -m mononav_rerun.screenshot RUN/flight.rrd docs/figures/viewer.png [--wait-s 40]

Three local processes: a static file server for the .rrd (with CORS, the viewer fetches it
from another port), Rerun's web viewer (``rerun --serve-web`` bound to 127.0.0.1), and Chromium
headless with software WebGL (SwiftShader), driven over the DevTools protocol
(``websocket-client``): it waits ``wait_s`` (the viewer's wasm loads and renders in software)
and captures the page. Needs Debian's ``chromium`` (``apt-get install chromium``). Both child
processes are ended with their whole process group (:mod:`mononav_rerun.processes`): ``rerun``
is a wrapper that starts the real binary, which would otherwise outlive each call.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import http.server
import json
import os
import shutil
import socket
import sys
import threading
import time
import urllib.parse
import urllib.request
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def find_browser():
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


def missing() -> str | None:
    """Why a screenshot cannot be taken here, or None."""
    if find_browser() is None:
        return "no Chromium on PATH (Debian: apt-get install chromium)"
    try:
        import websocket  # noqa: F401
    except ImportError:
        return "websocket-client is not installed (pip install websocket-client)"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _CorsHandler(http.server.SimpleHTTPRequestHandler):
    def end_headers(self):
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, *args):
        pass


def _wait_http(url: str, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while True:
        try:
            urllib.request.urlopen(url, timeout=2).read(1)
            return
        except Exception:
            if time.monotonic() > end:
                raise RuntimeError(f"{url}: not reachable after {timeout_s} s")
            time.sleep(0.2)


@contextlib.contextmanager
def web_viewer(env: dict):
    """Rerun's web viewer served on 127.0.0.1 (a free web and gRPC port): yields the web port;
    its process group is ended on the way out."""
    from .processes import rerun_command, start, stop

    web_port, grpc_port = _free_port(), _free_port()
    proc = start([*rerun_command(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
                  "--web-viewer-port", str(web_port)], env=env)
    try:
        _wait_http(f"http://127.0.0.1:{web_port}/", 30)
        yield web_port
    finally:
        stop(proc)


def screenshot(rrd, png, wait_s: float = 40.0, size=(1600, 1000), when: str | None = None,
               playback_speed: float | None = None, views: int = 1, eye=None, ready=None,
               max_wait_s: float = 120.0) -> Path:
    """Write ``png``: the web viewer with ``rrd`` loaded, after ``wait_s`` seconds; ``when``
    (e.g. ``frame@40``) puts the time cursor there (the viewer URL's ``#when=`` fragment).
    With ``playback_speed`` the flight blueprint is sent again (an .rbl beside a copy of the
    recording) with that speed, so that software rendering gets further into the flight.
    ``ready(png_bytes) -> bool``: after ``wait_s``, capture every few seconds until it holds
    (at most ``max_wait_s`` in all); the last capture is written either way."""
    why = missing()
    if why:
        raise RuntimeError(why)
    import websocket

    rrd, png = Path(rrd).resolve(), Path(png)
    env = dict(os.environ, CI=os.environ.get("CI") or "1")  # Rerun's analytics stay off (see docs/viewer.md)
    stack_of_servers = contextlib.ExitStack()
    files = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_CorsHandler, directory=str(rrd.parent)))
    threading.Thread(target=files.serve_forever, daemon=True).start()
    from .processes import start, stop

    cdp_port = _free_port()
    browser = None
    try:
        web_port = stack_of_servers.enter_context(web_viewer(env))
        browser = start([find_browser(), "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                         "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist",
                         f"--window-size={size[0]},{size[1]}", f"--remote-debugging-port={cdp_port}",
                         "--remote-allow-origins=*", "--user-data-dir=" + str(png.parent / ".chromium-profile"),
                         "about:blank"])
        _wait_http(f"http://127.0.0.1:{cdp_port}/json/version", 30)
        tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{cdp_port}/json"))
        page = next(t for t in tabs if t.get("type") == "page")
        ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=120)
        ids = iter(range(1, 10**6))

        def call(method, **params):
            i = next(ids)
            ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                reply = json.loads(ws.recv())
                if reply.get("id") == i:
                    if "error" in reply:
                        raise RuntimeError(f"Chromium {method}: {reply['error']}")
                    return reply.get("result", {})

        call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1], deviceScaleFactor=1, mobile=False)
        file_url = f"http://127.0.0.1:{files.server_address[1]}/{urllib.parse.quote(rrd.name)}"
        data_url = file_url + (f"#when={when}" if when else "")  # the fragment belongs to the data URL
        query = f"url={urllib.parse.quote(data_url, safe='')}"
        if playback_speed is not None:
            from .blueprint import flight_blueprint

            rbl = rrd.parent / (rrd.stem + ".screenshot.rbl")
            flight_blueprint(views, eye, playback_speed).save("mononav", str(rbl))
            rbl_url = f"http://127.0.0.1:{files.server_address[1]}/{urllib.parse.quote(rbl.name)}"
            query += f"&url={urllib.parse.quote(rbl_url, safe='')}"
        call("Page.navigate", url=f"http://127.0.0.1:{web_port}/?{query}")
        t0 = time.monotonic()
        time.sleep(wait_s)
        data = base64.b64decode(call("Page.captureScreenshot", format="png")["data"])
        while ready is not None and not ready(data) and time.monotonic() - t0 < max_wait_s:
            time.sleep(5.0)
            data = base64.b64decode(call("Page.captureScreenshot", format="png")["data"])
        ws.close()
        png.parent.mkdir(parents=True, exist_ok=True)
        png.write_bytes(data)
        return png
    finally:
        stop(browser)
        stack_of_servers.close()  # the web viewer's process group
        files.shutdown()
        shutil.rmtree(png.parent / ".chromium-profile", ignore_errors=True)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rrd", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--wait-s", type=float, default=40.0)
    ap.add_argument("--when", help="time cursor, e.g. frame@40 or sim_time@12s")
    ap.add_argument("--playback-speed", type=float, help="resend the flight blueprint with this playback speed")
    ap.add_argument("--eye", type=float, nargs=6, metavar=("X", "Y", "Z", "TX", "TY", "TZ"),
                    help="3D eye and look target of the resent blueprint")
    args = ap.parse_args(argv)
    eye = (args.eye[:3], args.eye[3:]) if args.eye else None
    print(screenshot(args.rrd, args.png, args.wait_s, when=args.when, playback_speed=args.playback_speed, eye=eye))
    return 0


if __name__ == "__main__":
    sys.exit(main())
