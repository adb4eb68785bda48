"""Exact swept-volume collision check with python-fcl.

The sampled check asks the map for the clearance of path *points*; an obstacle thinner than the
sample spacing can sit between two samples. The exact check sweeps a sphere of radius c along
each path segment (a capsule) and tests it against a box for every occupied cell near the path,
so any cell closer than c to any point of the path is found.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

# Segments shorter than this are checked as a sphere (a capsule needs a direction).
_MIN_SEGMENT_M = 1e-9


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z onto the unit vector ``direction`` (fcl capsules lie along z)."""
    d = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, d)
    x /= np.linalg.norm(x)
    y = np.cross(d, x)
    return np.stack([x, y, d], axis=1)


def _densify(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points along a polyline with at most ``spacing_m`` between neighbours (for the cell search)."""
    out = [points[:1]]
    for p, q in zip(points[:-1], points[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / spacing_m)))
        t = np.arange(1, n + 1) / n
        out.append(p + t[:, None] * (q - p))
    return np.concatenate(out)


class SweptVolumeCheck:
    """Capsules of radius ``radius_m`` along polylines against the occupied cells of a map.

    Built for a set of paths: only cells that could be within ``radius_m`` of one of them become
    fcl boxes, so the cost depends on the obstacles near the paths, not on the whole map.
    """

    def __init__(self, occupied_world_m: np.ndarray, voxel_size_m: float, radius_m: float, paths_world_m: np.ndarray):
        import fcl  # python-fcl; heavy, so imported only when the exact check is used

        self._fcl = fcl
        self.radius_m = float(radius_m)
        self.voxel_size_m = float(voxel_size_m)
        paths = np.asarray(paths_world_m, dtype=np.float64)
        paths = paths[None] if paths.ndim == 2 else paths  # (K, M, 3)
        cells = self._cells_near(np.asarray(occupied_world_m, dtype=np.float64).reshape(-1, 3), paths)
        self.cell_count = int(len(cells))
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        if len(cells):
            box = fcl.Box(self.voxel_size_m, self.voxel_size_m, self.voxel_size_m)
            self._objects = [fcl.CollisionObject(box, fcl.Transform(c)) for c in cells]
            self._manager.registerObjects(self._objects)
        self._manager.setup()

    def _cells_near(self, cells: np.ndarray, paths: np.ndarray) -> np.ndarray:
        if not len(cells):
            return cells
        # A cell matters when its box can come within radius of the path: its centre is within
        # radius + half the cell diagonal of the path (the densified path adds half a spacing).
        spacing = max(self.voxel_size_m, 0.25 * self.radius_m, 1e-3)
        reach = self.radius_m + 0.5 * np.sqrt(3.0) * self.voxel_size_m + 0.5 * spacing
        flat = paths.reshape(-1, 3)
        lo, hi = flat.min(axis=0) - reach, flat.max(axis=0) + reach
        cells = cells[np.all((cells >= lo) & (cells <= hi), axis=1)]
        if not len(cells):
            return cells
        dense = np.concatenate([_densify(p, spacing) for p in paths])
        d, _ = cKDTree(dense).query(cells, distance_upper_bound=reach)
        return cells[np.isfinite(d)]

    def _segment_object(self, p: np.ndarray, q: np.ndarray):
        fcl = self._fcl
        length = float(np.linalg.norm(q - p))
        middle = 0.5 * (p + q)
        if length < _MIN_SEGMENT_M:
            return fcl.CollisionObject(fcl.Sphere(self.radius_m), fcl.Transform(middle))
        return fcl.CollisionObject(fcl.Capsule(self.radius_m, length), fcl.Transform(_rotation_z_to(q - p), middle))

    def polyline_collides(self, points_world_m: np.ndarray) -> bool:
        """True when a capsule of any segment (or the single point) touches an occupied cell."""
        fcl = self._fcl
        pts = np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3)
        if self.cell_count == 0:
            return False
        pairs = zip(pts[:-1], pts[1:]) if len(pts) > 1 else [(pts[0], pts[0])]
        for p, q in pairs:
            data = fcl.CollisionData()
            self._manager.collide(self._segment_object(p, q), data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                return True
        return False

    def polylines_collide(self, paths_world_m: np.ndarray) -> np.ndarray:
        """(K, M, 3) paths -> (K,) bool collision flags."""
        paths = np.asarray(paths_world_m, dtype=np.float64)
        return np.array([self.polyline_collides(p) for p in paths], dtype=bool)


def swept_collisions(map_backend, paths_world_m: np.ndarray, radius_m: float) -> np.ndarray:
    """(K,) True where the swept capsule of path k touches an occupied cell of ``map_backend``."""
    paths = np.asarray(paths_world_m, dtype=np.float64)
    paths = paths[None] if paths.ndim == 2 else paths
    check = SweptVolumeCheck(map_backend.occupied_points(), map_backend.voxel_size_m, radius_m, paths)
    return check.polylines_collide(paths)
