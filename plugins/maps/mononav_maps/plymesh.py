"""Binary PLY triangle meshes of voxel cubes (for exporting an occupancy grid)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
# Two triangles per cube face, corners indexed as in _CORNERS (x major, z minor), outward.
_FACES = np.array([
    [0, 1, 3], [0, 3, 2],  # -x
    [4, 6, 7], [4, 7, 5],  # +x
    [0, 4, 5], [0, 5, 1],  # -y
    [2, 3, 7], [2, 7, 6],  # +y
    [0, 2, 6], [0, 6, 4],  # -z
    [1, 5, 7], [1, 7, 3],  # +z
])


def write_cubes_ply(path, centres_m: np.ndarray, edge_m: float, colors: np.ndarray | None = None) -> Path:
    """One cube of edge ``edge_m`` per centre; optional (N, 3) uint8 colours per cube."""
    path = Path(path)
    c = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
    n = len(c)
    vertices = (c[:, None, :] + _CORNERS[None] * edge_m).reshape(-1, 3).astype(np.float32)
    faces = (_FACES[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3).astype(np.int32)
    vfields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertices)}",
              "property float x", "property float y", "property float z"]
    if colors is not None:
        vfields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    v = np.empty(len(vertices), dtype=vfields)
    v["x"], v["y"], v["z"] = vertices.T
    if colors is not None:
        col = np.repeat(np.asarray(colors, dtype=np.uint8).reshape(-1, 3), 8, axis=0)
        v["red"], v["green"], v["blue"] = col.T
    f = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    f["n"] = 3
    f["i"] = faces
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(v.tobytes())
        fh.write(f.tobytes())
    return path


def height_colors(z_m: np.ndarray, lo_m: float, hi_m: float) -> np.ndarray:
    """A blue-to-red ramp over height, for readable exports."""
    t = np.clip((np.asarray(z_m) - lo_m) / max(hi_m - lo_m, 1e-9), 0.0, 1.0)
    return np.stack([255 * t, 64 + 0 * t, 255 * (1 - t)], axis=1).astype(np.uint8)
