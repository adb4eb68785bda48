"""The viewer's parameters (the ``viewer:`` config section) and how a mode is chosen.

    viewer: {type: rerun, mode: save}        # or: mononav run CONFIG --viewer rerun:save

Modes: ``save`` writes ``flight.rrd`` in the run folder only; ``spawn`` also opens the native
viewer; ``serve`` also serves the web viewer (gRPC on 9876, web page on ``address`` or 9090)
for a browser on another machine; ``connect`` also streams to a viewer already running (at
``address``, default the viewer's own). ``auto`` (the default): ``save`` when there is no
display, else ``spawn``. Every mode writes the file when the run has a folder.
"""

from __future__ import annotations

import os
import sys
from typing import Literal, Mapping, Optional

from pydantic import ConfigDict, Field, model_validator

from mononav_core.interfaces import Params

MODES = ("save", "spawn", "serve", "connect")
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"  # the viewer's default gRPC address
# A live viewer that went away must not hold the end of a run: Rerun gives up on an unreachable
# gRPC sink after about 8 s and drops its messages (the file sink is unaffected).
FLUSH_TIMEOUT_S = 10.0


class RerunParams(Params):
    """Parameters of the ``rerun`` viewer (unknown keys are errors, as for every component)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    mode: Literal["auto", "save", "spawn", "serve", "connect"] = Field(
        "auto", description="auto: save without a display, else spawn")
    address: Optional[str] = Field(None, description="connect: the viewer's gRPC URL; serve: the web viewer's port")
    file_name: str = Field("flight.rrd", min_length=1, pattern=r"^[^/\\]+\.rrd$",
                           description="recording written in the run folder")
    image_scale: float = Field(0.5, gt=0, le=1, description="images and depth are logged at this scale")
    jpeg_quality: int = Field(80, ge=10, le=100, description="colour images are logged JPEG-compressed")
    max_map_points: int = Field(30000, ge=0, description="map snapshot cap (evenly thinned); 0: no map")
    map_period_s: float = Field(1.0, ge=0, description="map snapshots at replans at least this far apart (vehicle clock)")
    known_slice: bool = Field(True, description="log the observed cells at flight height with each map snapshot")
    max_known_cells: int = Field(20000, ge=100, description="cap of the known-space slice (cells grow to fit)")

    @model_validator(mode="after")
    def _address_fits_mode(self):
        if self.address is not None:
            if self.mode not in ("connect", "serve"):
                raise ValueError(f"address: only modes connect (a URL) and serve (a port) take one, not {self.mode!r}")
            if self.mode == "serve" and not self.address.isdigit():
                raise ValueError(f"address: serve takes the web viewer's port number, got {self.address!r}")
            if self.mode == "connect" and not self.address.startswith(("rerun://", "rerun+http://", "rerun+https://")):
                raise ValueError(f"address: expected a URL like {DEFAULT_CONNECT_URL}, got {self.address!r}")
        return self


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
