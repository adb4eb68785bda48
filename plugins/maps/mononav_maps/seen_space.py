"""Observed space on a coarse grid, for a map that keeps only the space near surfaces (the TSDF).

A cell is seen once its centre has been in front of a depth measurement: it projects into the
image onto a pixel whose free depth is at least the centre's z-depth. The test is projective,
as TSDF integration itself decides which voxels a frame updates, so distant cells between the
pixels of a sparse ray fan are not left out. Only cells inside the obstacle height band are
tracked (outside it nothing is ever an obstacle, so nothing there needs to be known).

Storage: one byte per cell in blocks of 8^3 cells; it grows with the explored volume
(0.1 m cells: 512 bytes per 0.8 m cube).
"""

from __future__ import annotations

import numpy as np

from mononav_core.camera import PinholeCamera

from .blockstore import BlockStore, cells_of_points

_BLOCK = 8


class SeenSpace:
    """Cells of edge ``cell_m`` with centres in ``z_range_m`` that some frame has looked through."""

    def __init__(self, cell_m: float, z_range_m: tuple[float, float]):
        self.cell_m = float(cell_m)
        self.z_range_m = (float(z_range_m[0]), float(z_range_m[1]))
        self.store = BlockStore(_BLOCK, {"seen": (np.uint8, 0)})

    def add_frame(self, free_depth_m: np.ndarray, camera: PinholeCamera, T_world_camera: np.ndarray) -> None:
        """Mark the cells in front of the free depth (HxW z-depth; 0 where a pixel says nothing)."""
        valid = free_depth_m > 0
        if not valid.any():
            return
        far = float(free_depth_m[valid].max())
        R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
        # World box around the frustum out to the farthest free depth (pixel-edge corners).
        u = np.array([-0.5, camera.width - 0.5])
        v = np.array([-0.5, camera.height - 0.5])
        uu, vv = np.meshgrid(u, v)
        corners = np.stack([(uu.ravel() - camera.cx) / camera.fx * far, (vv.ravel() - camera.cy) / camera.fy * far,
                            np.full(4, far)], axis=1)
        world = np.concatenate([corners @ R.T + t, t[None]])
        lo, hi = world.min(axis=0), world.max(axis=0)
        lo[2], hi[2] = max(lo[2], self.z_range_m[0]), min(hi[2], self.z_range_m[1])
        c = self.cell_m
        first = np.ceil(lo / c - 1e-9).astype(np.int64)
        last = np.floor(hi / c + 1e-9).astype(np.int64)
        if np.any(last < first):
            return
        # Camera coordinates of the cell centres, R^T (p - t), built separably per axis (the box
        # is a grid), in float32: a cell centre is placed to ~1e-5 m at 100 m, far below a cell.
        xs, ys, zs = (np.arange(a, b + 1) for a, b in zip(first, last))
        Rf = R.astype(np.float32)
        offset = -(t @ R).astype(np.float32)
        px = (xs * c).astype(np.float32)[:, None] * Rf[0]
        py = (ys * c).astype(np.float32)[:, None] * Rf[1]
        pz = (zs * c).astype(np.float32)[:, None] * Rf[2] + offset
        pc = [px[:, None, None, k] + py[None, :, None, k] + pz[None, None, :, k] for k in range(3)]
        z = pc[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = camera.fx * pc[0] / z + camera.cx
            v = camera.fy * pc[1] / z + camera.cy
        inside = (z > 1e-6) & (u >= -0.5) & (u < camera.width - 0.5) & (v >= -0.5) & (v < camera.height - 0.5)
        ix, iy, iz = np.nonzero(inside)
        col = np.floor(u[ix, iy, iz] + 0.5).astype(np.int64)
        row = np.floor(v[ix, iy, iz] + 0.5).astype(np.int64)
        seen = z[ix, iy, iz] <= free_depth_m[row, col]
        if not seen.any():
            return
        cells = np.stack([xs[ix[seen]], ys[iy[seen]], zs[iz[seen]]], axis=1)
        slots, local = self.store.locate(cells, create=True)
        self.store.pool["seen"][slots, local[:, 0], local[:, 1], local[:, 2]] = 1

    def contains(self, points_world_m: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (N,) bool: inside a seen cell."""
        return self.store.get("seen", cells_of_points(points_world_m, self.cell_m)) > 0

    def clear(self) -> None:
        self.store.remove_blocks(self.store.block_coords())

    @property
    def cell_count(self) -> int:
        return int(len(self.store.nonzero_cells("seen")))

    @property
    def nbytes(self) -> int:
        return self.store.nbytes


def free_depth(depth_m: np.ndarray, valid: np.ndarray, beyond: np.ndarray, depth_max_m: float) -> np.ndarray:
    """How far each pixel's ray is known to be free: the measured depth, ``depth_max_m`` where the
    measurement lies beyond it (a beam longer than the maximum range still clears space up to
    that range: OctoMap's ``maxrange`` rule, Hornung et al. 2013), 0 where there is none."""
    out = np.where(valid, depth_m, 0.0).astype(np.float32)
    out[beyond & ~valid] = np.float32(depth_max_m)
    return out


def beyond_range(raw_depth_m: np.ndarray, depth_max_m: float) -> np.ndarray:
    """Pixels whose raw depth is finite and farther than ``depth_max_m``."""
    d = np.asarray(raw_depth_m)
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (d > depth_max_m)

