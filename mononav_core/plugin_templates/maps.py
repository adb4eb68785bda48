"""The ``maps`` template of ``mononav new-plugin``: a surface-voxel map (placeholders: see the package)."""

__all__ = ["MAP"]

MAP = {
    "$package/__init__.py": '''"""$dist: the ``$name`` map (surface voxels of the last frames, KD-tree clearance)."""

from __future__ import annotations

from collections import Counter, deque
from pathlib import Path

import numpy as np
from pydantic import Field, field_validator
from scipy.spatial import cKDTree

from mononav_core.camera import PinholeCamera
from mononav_core.geometry import check_rigid, transform_points
from mononav_core.interfaces import MapBackend, Params
from mononav_core.plyio import write_ply_points
from mononav_core.types import DepthImage

__all__ = ["${cls}Map"]

_FORMAT = "$name-map-1"


class ${cls}Params(Params):
    voxel_size_m: float = Field(0.1, gt=0, le=1.0, description="Edge of a cell.")
    max_clearance_m: float = Field(1.5, ge=1.0, le=10.0, description="Clearances beyond this read as this.")
    depth_max_m: float = Field(6.0, gt=0, description="Readings farther than this are ignored.")
    obstacle_min_z_m: float = Field(0.1, description="Surfaces lower than this (the floor) are not obstacles.")
    obstacle_max_z_m: float = Field(2.4, description="Surfaces higher than this (the ceiling) are not obstacles.")
    window_frames: int = Field(0, ge=0, description="Keep the surfaces of the last N frames only (0: all).")
    unknown: str = Field("free", description="How unseen space counts: only 'free' (this map does not carve).")

    @field_validator("unknown")
    @classmethod
    def _free_only(cls, v):
        if v != "free":
            raise ValueError(f"unknown: {v!r} is not supported (this map records surfaces only, not seen free "
                             "space, so unseen space cannot count as occupied); use 'free'")
        return v


class ${cls}Map(MapBackend):
    """Every usable depth reading between the floor and ceiling bands marks its cell occupied;
    ``clearance`` is the exact distance to the nearest occupied cell centre (KD-tree, rebuilt
    after each change), capped at ``max_clearance_m``. ``known`` is True in occupied cells only:
    the map does not carve the free space a ray crossed (replace that with ray casting for a
    map that does)."""

    Params = ${cls}Params

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        self._frames: deque = deque()  # cells (K, 3) int64 of each frame in the window
        self._count: Counter = Counter()  # cell -> frames in the window that saw it
        self._tree = None

    @property
    def max_clearance_m(self) -> float:
        return self.params.max_clearance_m

    @property
    def voxel_size_m(self) -> float:
        return self.params.voxel_size_m

    # -- fusion ---------------------------------------------------------------------------------
    def integrate(self, depth, T_world_camera, color=None) -> None:
        # Every check comes before the map changes: a refused frame leaves it as it was.
        if not isinstance(depth, DepthImage):
            raise ValueError(f"integrate: depth must be a DepthImage, got {type(depth).__name__}")
        camera = depth.camera
        if type(camera) is not PinholeCamera:
            raise ValueError(f"integrate: depth camera must be an undistorted pinhole camera, got {type(camera).__name__}")
        d = np.asarray(depth.depth_m)
        if d.shape != camera.shape:
            raise ValueError(f"integrate: depth image is {d.shape} but its camera is {camera.shape}")
        T = check_rigid(T_world_camera, "integrate: T_world_camera")
        if color is not None:
            color = np.asarray(color)
            if color.shape != d.shape + (3,) or color.dtype != np.uint8:
                raise ValueError(f"integrate: color must be {d.shape + (3,)} uint8, got {color.dtype} {color.shape}")
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(d) & (d > 0) & (d <= self.params.depth_max_m)
        rays = camera.ray_directions()[ok]
        points = transform_points(T, rays * (d[ok] / rays[:, 2])[:, None])
        keep = (points[:, 2] >= self.params.obstacle_min_z_m) & (points[:, 2] <= self.params.obstacle_max_z_m)
        cells = np.unique(np.floor(points[keep] / self.params.voxel_size_m).astype(np.int64), axis=0)
        self._add(cells)

    def _add(self, cells: np.ndarray) -> None:
        self._frames.append(cells)
        self._count.update(map(tuple, cells.tolist()))
        if self.params.window_frames and len(self._frames) > self.params.window_frames:
            self._count.subtract(map(tuple, self._frames.popleft().tolist()))
            self._count = +self._count  # drop cells no frame in the window saw
        self._tree = None

    # -- queries ----------------------------------------------------------------------------------
    @staticmethod
    def _points(points_world_m, what: str) -> np.ndarray:
        p = np.asarray(points_world_m, dtype=np.float64)
        p = p.reshape(1, 3) if p.shape == (3,) else p
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"{what}: points must have shape (N, 3), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"{what}: points contain NaN or inf")
        return p

    def _cells(self) -> np.ndarray:
        return np.array(sorted(self._count), dtype=np.int64).reshape(-1, 3)

    def occupied_points(self) -> np.ndarray:
        return (self._cells() + 0.5) * self.params.voxel_size_m

    def clearance(self, points_world_m) -> np.ndarray:
        p = self._points(points_world_m, "clearance")
        if not self._count:
            return np.full(len(p), self.max_clearance_m)
        if self._tree is None:
            self._tree = cKDTree(self.occupied_points())
        d, _ = self._tree.query(p, distance_upper_bound=self.max_clearance_m)
        return np.minimum(d, self.max_clearance_m).astype(np.float64)

    def known(self, points_world_m) -> np.ndarray:
        p = self._points(points_world_m, "known")
        cells = np.floor(p / self.params.voxel_size_m).astype(np.int64)
        return np.array([tuple(c) in self._count for c in cells.tolist()], dtype=bool)

    # -- files --------------------------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        path = Path(path).with_suffix(".npz")
        frames = list(self._frames)
        np.savez(path, format=np.array(_FORMAT), params=np.array(self.params.model_dump_json()),
                 sizes=np.array([len(f) for f in frames], dtype=np.int64),
                 cells=np.concatenate(frames) if frames else np.zeros((0, 3), np.int64))
        return path

    @classmethod
    def load(cls, path: Path, context=None) -> "${cls}Map":
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["format"]) != _FORMAT:
                    raise ValueError
                params = cls.Params.model_validate_json(str(data["params"]))
                sizes, cells = data["sizes"], data["cells"]
        except Exception:
            raise ValueError(f"{path}: not a $name map file (format {_FORMAT})") from None
        m = cls(params, context)
        for chunk in np.split(cells, np.cumsum(sizes)[:-1]) if len(sizes) else []:
            m._add(chunk.astype(np.int64).reshape(-1, 3))
        return m

    def export_ply(self, folder: Path, stem: str = "map") -> list[Path]:
        """The occupied cell centres, and a mesh of the occupied cells as cubes."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        centres = self.occupied_points()
        return [write_ply_points(folder / f"{stem}_occupied.ply", centres),
                _write_cubes(folder / f"{stem}_cubes.ply", centres, self.params.voxel_size_m)]

    def stats(self) -> dict:
        cells = len(self._count)
        return {"occupied_cells": cells, "frames_in_window": len(self._frames),
                "bytes": int(sum(f.nbytes for f in self._frames) + 100 * cells) or 1}


_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_QUADS = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])


def _write_cubes(path: Path, centres: np.ndarray, size_m: float) -> Path:
    """A binary PLY mesh: one cube (8 vertices, 6 quads) per cell centre."""
    vertices = (centres[:, None, :] + size_m * _CORNERS[None]).reshape(-1, 3).astype("<f4")
    faces = (_QUADS[None] + 8 * np.arange(len(centres))[:, None, None]).reshape(-1, 4)
    header = ("ply\\nformat binary_little_endian 1.0\\n"
              f"element vertex {len(vertices)}\\nproperty float x\\nproperty float y\\nproperty float z\\n"
              f"element face {len(faces)}\\nproperty list uchar int vertex_indices\\nend_header\\n")
    rows = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (4,))])
    rows["n"], rows["v"] = 4, faces
    path.write_bytes(header.encode("ascii") + vertices.tobytes() + rows.tobytes())
    return path
''',
    "tests/test_contract.py": '''"""The core's map contract, run against ${cls}Map."""

import pytest

from mononav_core.interfaces import Context
from mononav_core.testing.maps import MapBackendContract
from $package import ${cls}Map


class Test${cls}Contract(MapBackendContract):
    frames_for_confidence = 1  # one frame makes a surface an obstacle
    carves_free_space = False  # known() is True in occupied cells only
    supports_unknown_occupied = False  # refused with a ValueError naming 'unknown'

    @pytest.fixture
    def map_factory(self):
        return lambda **params: ${cls}Map(${cls}Map.Params(**params), Context(seed=0))
''',
}
