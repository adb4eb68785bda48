"""Minimal PLY I/O for point clouds (no Open3D needed): write binary vertices, read a vertex
list back, tell a torn binary file."""

from __future__ import annotations

from pathlib import Path
import os
from typing import Optional

import numpy as np

from .errors import InputError

__all__ = ["write_ply_points", "read_ply_points", "ply_incomplete"]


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


# The PLY format's scalar types as NumPy dtypes (little-endian, as the binary files we read are).
_PLY_DTYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8", "uchar": "u1", "uint8": "u1",
               "char": "i1", "int8": "i1", "ushort": "<u2", "uint16": "<u2", "short": "<i2", "int16": "<i2",
               "uint": "<u4", "uint32": "<u4", "int": "<i4", "int32": "<i4"}


def read_ply_points(path: str | os.PathLike[str]) -> np.ndarray:
    """(N, 3) float64 x, y, z of a PLY's vertex element, binary little-endian or ASCII (the map
    exports, the viewer's and MCAP's map layers). Anything else is one :class:`InputError` line."""
    path = Path(path)
    fmt: Optional[str] = None
    try:
        with open(path, "rb") as f:
            if f.readline().strip() != b"ply":
                raise InputError(f"{path}: not a PLY file")
            count, props, in_vertex = 0, [], False
            while True:
                line = f.readline()
                if not line:
                    raise InputError(f"{path}: PLY header without end_header")
                words = line.decode("ascii", "replace").split()
                if not words:
                    continue
                if words[0] == "format":
                    fmt = words[1]
                elif words[0] == "element":
                    in_vertex = words[1] == "vertex"
                    if in_vertex:
                        count = int(words[2])
                elif words[0] == "property" and in_vertex:
                    if words[1] == "list" or words[1] not in _PLY_DTYPES:  # variable-length or unknown rows
                        raise InputError(f"{path}: unsupported vertex property {' '.join(words[1:])}")
                    props.append((words[2], _PLY_DTYPES[words[1]]))
                elif words[0] == "end_header":
                    break
            names = [n for n, _ in props]
            if fmt == "binary_little_endian":
                data = np.frombuffer(f.read(count * np.dtype(props).itemsize), dtype=props, count=count)
                return np.stack([data["x"], data["y"], data["z"]], axis=1).astype(np.float64)
            if fmt == "ascii":
                rows = np.loadtxt(f, max_rows=count, ndmin=2)
                return rows[:, [names.index("x"), names.index("y"), names.index("z")]].astype(np.float64)
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: cannot read the PLY file ({type(exc).__name__}: {exc})") from None
    raise InputError(f"{path}: unsupported PLY format {fmt!r}")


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
