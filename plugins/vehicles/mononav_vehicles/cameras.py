"""Named cameras of the vehicles distribution (entry-point group ``mononav.cameras``).

Light on purpose: the core imports this module only to resolve one of these names.
"""

from __future__ import annotations

from mononav_core.camera import RadTanCamera

__all__ = ["WOLFWHOOP_WT05"]

# The demo flight's Wolfwhoop WT05 calibration (shared/datasets/mononav-demo-hallway/intrinsics.json,
# OpenCV radial-tangential, 640x480 analog capture).
WOLFWHOOP_WT05 = RadTanCamera(
    width=640,
    height=480,
    fx=210.24118591854983,
    fy=211.4846805698751,
    cx=318.51182284207556,
    cy=252.48457990317036,
    k1=0.19941623511989434,
    k2=-0.20736409267316344,
    p1=0.0007040531507409564,
    p2=0.0008060182732909919,
    k3=0.047875485130274044,
)
