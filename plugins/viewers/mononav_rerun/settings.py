"""What the viewer does, and how a user switches it on.

Today the core config has no ``viewer:`` section and a hook plugin cannot add flags to
``mononav run``, so a run is switched on by the environment variable (read at run start)::

    MONONAV_VIEWER=rerun                      # save when there is no display, else spawn
    MONONAV_VIEWER=rerun:save                 # flight.rrd in the run folder only
    MONONAV_VIEWER=rerun:spawn                # also open the native viewer
    MONONAV_VIEWER=rerun:serve[:WEB_PORT]     # also serve the web viewer (gRPC on 9876)
    MONONAV_VIEWER=rerun:connect[:URL]        # also stream to a running viewer

Every mode writes ``flight.rrd`` in the run folder when the run has one. Unset, empty or
``off``: the plugin does nothing (each hook returns at once). ``ViewerParams`` is the shape a
``viewer: {type: rerun, ...}`` config section would validate against.
"""

from __future__ import annotations

import os
import sys
from typing import Literal, Mapping, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from mononav_core.errors import ConfigError

ENV = "MONONAV_VIEWER"
MODES = ("save", "spawn", "serve", "connect")
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"  # the viewer's default gRPC address


class ViewerParams(BaseModel):
    """Settings of the Rerun viewer plugin (unknown keys are errors, as for every Params)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    type: Literal["rerun"] = "rerun"
    mode: Literal["auto", "save", "spawn", "serve", "connect"] = Field(
        "auto", description="auto: save without a display, else spawn")
    address: Optional[str] = Field(None, description="connect: the viewer's gRPC URL; serve: the web viewer's port")
    file_name: str = Field("flight.rrd", min_length=1, description="recording written in the run folder")
    image_scale: float = Field(0.5, gt=0, le=1, description="images and depth are logged at this scale")
    jpeg_quality: int = Field(80, ge=10, le=100, description="colour images are logged JPEG-compressed")
    max_map_points: int = Field(30000, ge=0, description="map snapshot cap (evenly thinned); 0: no map")
    map_period_s: float = Field(0.0, ge=0, description="map snapshots at replans at least this far apart (vehicle clock)")
    known_slice: bool = Field(True, description="log the known (observed) cells at flight height with each map snapshot")
    max_known_cells: int = Field(20000, ge=100, description="cap of the known-space slice (cells grow to fit)")


def has_display(environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> bool:
    """Whether a native viewer window can open: macOS and Windows always, elsewhere an X11 or
    Wayland display."""
    if platform == "darwin" or platform.startswith("win"):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def resolve_mode(params: ViewerParams, environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> str:
    if params.mode != "auto":
        return params.mode
    return "spawn" if has_display(environ, platform) else "save"


def parse_viewer_value(value: Optional[str], source: str = ENV) -> Optional[ViewerParams]:
    """``rerun[:MODE[:ADDRESS]]`` -> ViewerParams; None when off. One-line ConfigError naming
    ``source`` for anything else."""
    if value is None or value.strip().lower() in ("", "off", "none", "0", "false"):
        return None
    kind, _, rest = value.strip().partition(":")
    if kind != "rerun":
        raise ConfigError(f"{source}={value!r}: unknown viewer {kind!r}; expected rerun[:MODE[:ADDRESS]] "
                          f"with MODE one of {', '.join(MODES)} (or unset / off)")
    mode, _, address = rest.partition(":")
    mode = mode or "auto"
    if mode not in ("auto", *MODES):
        raise ConfigError(f"{source}={value!r}: unknown mode {mode!r}; expected one of {', '.join(MODES)}")
    if address and mode not in ("connect", "serve"):
        raise ConfigError(f"{source}={value!r}: only connect (a URL) and serve (a port) take an address")
    if mode == "serve" and address and not address.isdigit():
        raise ConfigError(f"{source}={value!r}: serve takes a web viewer port number, got {address!r}")
    try:
        return ViewerParams(mode=mode, address=address or None)
    except ValidationError as exc:  # pragma: no cover - the checks above cover the fields set here
        raise ConfigError(f"{source}={value!r}: {exc.errors()[0]['msg']}") from None


def viewer_from_environment(environ: Mapping[str, str] = os.environ) -> Optional[ViewerParams]:
    return parse_viewer_value(environ.get(ENV))
