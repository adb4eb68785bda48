"""Geometric queries on a world mesh: ray casts, exact distances, free-space tests.

Both rendering and collision use Open3D's RaycastingScene (Embree BVH): ``cast_rays`` for the
camera, ``compute_closest_points`` for the exact point-to-triangle distance that decides
collisions and clearance (the body is a sphere, so it touches the world exactly when the
distance of its centre to the nearest triangle drops below its radius).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from mononav_core.open3d_loader import import_open3d

from .worlds import World

# 26 directions (cube faces, edges, corners) for the "is this point enclosed" test.
_DIRECTIONS = np.array(
    [[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)], dtype=np.float64
)
_DIRECTIONS /= np.linalg.norm(_DIRECTIONS, axis=1, keepdims=True)


class WorldScene:
    """A world's mesh in a ray-casting BVH."""

    def __init__(self, world: World):
        o3d = import_open3d()
        self._o3d = o3d
        self.world = world
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(world.vertices_m, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(world.triangles, dtype=np.uint32)),
        )

    def cast(self, rays: np.ndarray) -> dict:
        """(..., 6) float32 rays [origin, unit direction] -> dict of numpy arrays
        ``t_hit`` (..., inf on a miss), ``primitive_ids`` (...), ``primitive_normals`` (..., 3)."""
        out = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))
        return {
            "t_hit": out["t_hit"].numpy(),
            "primitive_ids": out["primitive_ids"].numpy(),
            "primitive_normals": out["primitive_normals"].numpy(),
        }

    def cast_depth(self, rays: np.ndarray) -> np.ndarray:
        """Hit distance only (inf on a miss)."""
        out = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))
        return out["t_hit"].numpy()

    def cast_depth_ids(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hit distance (inf on a miss) and primitive id (0xFFFFFFFF on a miss)."""
        out = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))
        return out["t_hit"].numpy(), out["primitive_ids"].numpy()

    def closest(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points -> (N,) float64 exact distances to the mesh and (N, 3) closest points."""
        p = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
        out = self._scene.compute_closest_points(self._o3d.core.Tensor(p))
        closest = out["points"].numpy().astype(np.float64)
        return np.linalg.norm(closest - p.astype(np.float64), axis=1), closest

    def distance(self, points_m: np.ndarray) -> np.ndarray:
        return self.closest(points_m)[0]

    def free_space_problem(self, point_m, radius_m: float) -> Optional[str]:
        """None when a sphere of ``radius_m`` at ``point_m`` is in the world's free space;
        otherwise why not (touching a surface, inside a solid, outside the world)."""
        p = np.asarray(point_m, dtype=np.float64).reshape(3)
        d = float(self.distance(p[None])[0])
        if d < radius_m:
            return f"it is {d:.3f} m from a surface, closer than the body radius {radius_m} m"
        rays = np.hstack([np.tile(p, (len(_DIRECTIONS), 1)), _DIRECTIONS]).astype(np.float32)
        out = self.cast(rays)
        hit = np.isfinite(out["t_hit"])
        if not hit.all():
            return "it is outside the world (rays from it escape to infinity)"
        if self.world.closed_solids:
            # Inside a closed solid, the first surface seen in any direction faces away.
            facing = np.einsum("ij,ij->i", out["primitive_normals"].astype(np.float64), _DIRECTIONS)
            if np.any(facing > 1e-6):
                return "it is inside a wall or an obstacle"
        return None
