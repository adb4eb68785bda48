"""Minimal binary PLY writer for point clouds (no Open3D needed for simple exports)."""

from __future__ import annotations

from pathlib import Path
import os
from typing import Optional

import numpy as np

__all__ = ["write_ply_points", "ply_incomplete"]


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


_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def ply_incomplete(path: str | os.PathLike[str]) -> Optional[str]:
    """Why a binary PLY is not whole (None when it is, or when it cannot be told: ASCII, lists).

    Open3D's writers report success after RPly failed to write part of the vertices on a full
    disk (24 N5: a torn ``map_surface.ply`` was kept): the body must hold exactly the bytes the
    header's elements and fixed-size properties promise (the PLY format: header, then the data)."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(65536)
    end = head.find(b"end_header\n")
    if end < 0:
        return "no end_header in the first 64 KiB"
    lines = head[:end].decode("ascii", "replace").splitlines()
    if not any(ln.startswith("format binary") for ln in lines):
        return None
    total, count, props = 0, 0, 0
    for ln in lines + ["element end 0"]:
        parts = ln.split()
        if parts[:1] == ["element"] and len(parts) >= 3:
            total += count * props
            count, props = int(parts[2]), 0
        elif parts[:1] == ["property"] and len(parts) >= 3:
            if parts[1] == "list":
                return None  # variable-length rows: the size cannot be told from the header
            props += _PLY_SIZES.get(parts[1], 0)
    body = size - (end + len(b"end_header\n"))
    return None if body == total else f"{body} bytes of data where the header promises {total}"
