"""The viewer's parameters (the ``viewer:`` config section) and how a mode is chosen.

    viewer: {type: rerun, mode: save}        # or: mononav run CONFIG --viewer rerun:save

Modes: ``save`` writes ``flight.rrd`` in the run folder only; ``spawn`` also opens the native
viewer (``rerun`` on PATH, listening on ``address`` or 9876); ``serve`` also serves the web
viewer from a ``rerun --serve-web`` child bound to localhost (``address``: ``PORT`` or
``HOST:PORT`` of the web page, default 9090; ``HOST`` 0.0.0.0 for a browser on another machine),
until the run ends or, with ``keep_serving``, until Ctrl-C; ``connect`` also streams to a viewer
already running (at ``address``, default the viewer's own). ``auto`` (the default): ``save``
when there is no display, else ``spawn``. Every mode writes the file when the run has a folder;
a live viewer that cannot be started or reached is one warning line before the flight, which
then goes on with the file only.
"""

from __future__ import annotations

import os
import sys
from typing import Literal, Mapping, Optional

from pydantic import ConfigDict, Field, field_validator, model_validator

from mononav_core.interfaces import Params

MODES = ("save", "spawn", "serve", "connect")
DEFAULT_VIEWER_PORT = 9876  # the native viewer's gRPC port (Rerun's default)
DEFAULT_CONNECT_URL = f"rerun+http://127.0.0.1:{DEFAULT_VIEWER_PORT}/proxy"  # the viewer's default gRPC address
DEFAULT_WEB_PORT = 9090  # Rerun's web viewer page
SERVE_HOST = "127.0.0.1"  # serve binds localhost unless the address names another host
# A live viewer that went away must not hold the end of a run: Rerun gives up on an unreachable
# gRPC sink after about 8 s and drops its messages (the file sink is unaffected).
FLUSH_TIMEOUT_S = 10.0


class RerunParams(Params):
    """Parameters of the ``rerun`` viewer (unknown keys are errors, as for every component)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    mode: Literal["auto", "save", "spawn", "serve", "connect"] = Field(
        "auto", description="auto: save without a display, else spawn")
    address: Optional[str] = Field(
        None, description="connect: the viewer's gRPC URL; spawn: the viewer's port (9876); "
                          "serve: the web page's PORT or HOST:PORT (127.0.0.1:9090; 0.0.0.0:PORT for other machines)")
    keep_serving: bool = Field(False, description="serve: after the run, keep the web viewer up until Ctrl-C")
    file_name: str = Field("flight.rrd", min_length=1, pattern=r"^[^/\\]+\.rrd$",
                           description="recording written in the run folder")
    image_scale: float = Field(0.5, gt=0, le=1, description="images and depth are logged at this scale")
    jpeg_quality: int = Field(80, ge=10, le=100, description="colour images are logged JPEG-compressed")
    max_map_points: int = Field(30000, ge=0, description="map snapshot cap (evenly thinned); 0: no map")
    map_period_s: float = Field(1.0, ge=0, description="map snapshots at replans at least this far apart (vehicle clock)")
    known_slice: bool = Field(True, description="log the observed cells at flight height with each map snapshot")
    max_known_cells: int = Field(20000, ge=100, description="cap of the known-space slice (cells grow to fit)")

    @field_validator("address", mode="before")
    @classmethod
    def _port_as_text(cls, value):
        return str(value) if isinstance(value, int) and not isinstance(value, bool) else value  # `address: 9090` in YAML

    @model_validator(mode="after")
    def _address_fits_mode(self):
        if self.address is not None:
            if self.mode not in ("connect", "serve", "spawn"):
                raise ValueError(f"address: only modes connect (a URL), spawn (a port) and serve ([HOST:]PORT) "
                                 f"take one, not {self.mode!r}")
            if self.mode == "serve":
                serve_address(self.address)
            elif self.mode == "spawn":
                _port(self.address, "spawn takes the viewer's port number")  # 1-65535
            else:
                connect_host_port(self.address)
        if self.keep_serving and self.mode != "serve":
            raise ValueError(f"keep_serving: only mode serve keeps a server up, not {self.mode!r}")
        return self


def _port(text: str, what: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise ValueError(f"address: {what} (1-65535), got {text!r}")
    return int(text)


def serve_address(address: Optional[str]) -> tuple[str, int, bool]:
    """(host, web port, port given) of a serve address: ``PORT`` or ``HOST:PORT`` (``[IPv6]:PORT``)."""
    if address is None:
        return SERVE_HOST, DEFAULT_WEB_PORT, False
    host, sep, port = address.rpartition(":")
    host = host.strip("[]") if sep else SERVE_HOST
    if sep and (not host or any(c.isspace() or c in "/?#@" for c in host)):
        raise ValueError(f"address: serve takes PORT or HOST:PORT, got {address!r}")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"address: serve takes the web viewer's PORT or HOST:PORT, with a port number 1-65535, "
                         f"got {address!r}")
    return host, int(port), True


def connect_host_port(url: str) -> tuple[str, int]:
    """(host, port) a connect URL's viewer listens on (``rerun+http://HOST:PORT/proxy``)."""
    from urllib.parse import urlsplit

    if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise ValueError(f"address: expected a URL like {DEFAULT_CONNECT_URL}, got {url!r}")
    parts = urlsplit(url.replace("rerun+", "", 1) if url.startswith("rerun+") else "https" + url[len("rerun"):])
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"address: the port of {url!r} is out of range (1-65535)") from None
    if not parts.hostname:
        raise ValueError(f"address: expected a URL like {DEFAULT_CONNECT_URL}, got {url!r}")
    return parts.hostname, port or (443 if parts.scheme == "https" else 80)


def has_display(environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> bool:
    """Whether a native viewer window can open: macOS and Windows always, elsewhere an X11 or
    Wayland display."""
    if platform == "darwin" or platform.startswith("win"):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def resolve_mode(params: RerunParams, environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> str:
    if params.mode != "auto":
        return params.mode
    return "spawn" if has_display(environ, platform) else "save"
