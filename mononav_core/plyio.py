"""Minimal binary PLY writer for point clouds (no Open3D needed for simple exports)."""

from __future__ import annotations

from pathlib import Path
import os
from typing import Optional

import numpy as np

__all__ = ["write_ply_points"]


def write_ply_points(path: str | os.PathLike[str], points: np.ndarray, colors: Optional[np.ndarray] = None) -> Path:
    """Write (N, 3) float points and optional (N, 3) uint8 colours as binary little-endian PLY."""
    path = Path(path)
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(points)}",
              "property float x", "property float y", "property float z"]
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        header += ["property uchar red", "property uchar green", "property uchar blue"]
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    header.append("end_header")
    data = np.empty(len(points), dtype=fields)
    data["x"], data["y"], data["z"] = points.T
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
        data["red"], data["green"], data["blue"] = c.T
    from .atomic import atomic_path

    with atomic_path(path) as tmp:  # complete or absent, even on a full disk
        with open(tmp, "wb") as f:
            f.write(("\n".join(header) + "\n").encode("ascii"))
            f.write(data.tobytes())
    return path
