"""Test doubles for plugin tests: a map built from a set of occupied points.

``PointSetMap`` answers ``clearance`` with a KD-tree over given obstacle points, exactly, so
planner tests can state obstacles analytically without a real map backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import numpy as np
from scipy.spatial import cKDTree

from ..interfaces import Context, MapBackend, Params
from ..types import DepthImage

__all__ = ["PointSetMap", "wall_points"]


class PointSetMap(MapBackend[Any]):
    """Occupied points given up front; everything is known unless ``known_box`` limits it."""

    def __init__(
        self,
        occupied_world_m: np.ndarray,
        max_clearance_m: float = 2.0,
        unknown_policy: str = "free",
        known_box: Optional[tuple[np.ndarray, np.ndarray]] = None,
        voxel_size_m: float = 0.05,
    ) -> None:
        super().__init__(Params(), Context())
        self._points = np.asarray(occupied_world_m, dtype=np.float64).reshape(-1, 3)
        self._tree = cKDTree(self._points) if len(self._points) else None
        self._max = float(max_clearance_m)
        self._policy = unknown_policy
        self._known_box = known_box
        self._voxel = voxel_size_m

    @property
    def max_clearance_m(self) -> float:
        return self._max

    @property
    def unknown_policy(self) -> str:
        return self._policy

    @property
    def voxel_size_m(self) -> float:
        return self._voxel

    def integrate(self, depth: DepthImage, T_world_camera: np.ndarray, color: Optional[np.ndarray] = None) -> None:
        raise TypeError("PointSetMap is fixed; it does not integrate depth")

    def known(self, points_world_m: np.ndarray) -> np.ndarray:
        p = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        if self._known_box is None:
            return np.ones(len(p), dtype=bool)
        lo, hi = self._known_box
        return np.all((p >= lo) & (p <= hi), axis=1)

    def clearance(self, points_world_m: np.ndarray) -> np.ndarray:
        p = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        if self._tree is None:
            d = np.full(len(p), self._max)
        else:
            d, _ = self._tree.query(p, distance_upper_bound=self._max)
            d = np.minimum(d, self._max)
        if self._policy == "occupied":
            d = np.where(self.known(p), d, 0.0)
        return d

    def occupied_points(self) -> np.ndarray:
        return self._points.copy()

    def save(self, path: Path) -> Path:
        path = Path(path)
        np.save(path, self._points)
        return path

    @classmethod
    def load(cls, path: Path, context: Optional[Context] = None) -> "PointSetMap":
        return cls(np.load(path))

    def export_ply(self, folder: Path, stem: str = "map") -> list[Path]:
        from ..plyio import write_ply_points

        out = Path(folder) / f"{stem}.ply"
        write_ply_points(out, self._points)
        return [out]

    def stats(self) -> dict[str, Any]:
        return {"occupied_cells": int(len(self._points)), "bytes": int(self._points.nbytes)}


def wall_points(start_xy: tuple[float, float], end_xy: tuple[float, float], z_range: tuple[float, float] = (0.0, 1.5), spacing_m: float = 0.05) -> np.ndarray:
    """Points on a vertical wall segment from ``start_xy`` to ``end_xy`` (world metres)."""
    start, end = np.asarray(start_xy, float), np.asarray(end_xy, float)
    n = max(2, int(np.linalg.norm(end - start) / spacing_m) + 1)
    nz = max(2, int((z_range[1] - z_range[0]) / spacing_m) + 1)
    t = np.linspace(0, 1, n)
    xy = start + t[:, None] * (end - start)
    z = np.linspace(z_range[0], z_range[1], nz)
    return np.array([[x, y, zz] for x, y in xy for zz in z])
