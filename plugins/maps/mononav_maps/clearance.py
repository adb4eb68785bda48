"""Capped Euclidean distance field maintained incrementally, block by block.

The field stores, for every cell near an obstacle, the distance (m) from the cell centre to
the nearest obstacle cell centre, capped at ``max_clearance_m``. Backends report the cells whose
obstacle state changed (``mark_dirty``); ``update`` recomputes only the blocks within
``max_clearance_m`` of those changes, with an exact EDT (scipy) over each tile of affected
blocks plus a margin of ``max_clearance_m``. So the work per frame scales with what the frame
changed and a query is a few hash lookups, whatever the size of the map.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy import ndimage

from .blockstore import BlockStore, pack, unpack

ObstacleRegion = Callable[[np.ndarray, np.ndarray], np.ndarray]


class ClearanceField:
    """Distance to the nearest obstacle, capped, stored sparsely (blocks without any obstacle
    within the cap are not stored and read as the cap).

    ``z_cells``: inclusive range of cell z indices that can hold obstacles (the height band);
    blocks farther than the cap from it are never stored.
    """

    def __init__(self, voxel_size_m: float, max_clearance_m: float, z_cells: tuple[int, int],
                 block_size: int = 8, tile_blocks: int = 12):
        self.voxel_size_m = float(voxel_size_m)
        self.max_clearance_m = float(max_clearance_m)
        self.radius_cells = int(math.ceil(max_clearance_m / voxel_size_m))
        self.block_size = int(block_size)
        self.tile_blocks = int(tile_blocks)
        self.margin_blocks = int(math.ceil(self.radius_cells / self.block_size))
        self.z_cells = (int(z_cells[0]), int(z_cells[1]))
        B = self.block_size
        self._z_blocks = ((self.z_cells[0] - self.radius_cells) // B, (self.z_cells[1] + self.radius_cells) // B)
        self.store = BlockStore(B, {"distance": (np.float32, np.float32(self.max_clearance_m))})
        self._dirty: list[np.ndarray] = []
        m = self.margin_blocks
        r = np.arange(-m, m + 1)
        self._offsets = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)

    @property
    def pending(self) -> bool:
        return bool(self._dirty)

    def mark_dirty(self, cells: np.ndarray) -> None:
        """Cells whose obstacle state may have changed."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        if len(cells):
            self._dirty.append(np.unique(pack(np.floor_divide(cells, self.block_size))))

    def mark_dirty_blocks(self, block_coords: np.ndarray, block_size: int) -> None:
        """Blocks of another grid (``block_size`` cells per side) whose obstacles may have changed."""
        coords = np.asarray(block_coords, dtype=np.int64).reshape(-1, 3)
        if not len(coords):
            return
        lo = coords * block_size
        hi = lo + block_size - 1
        mine_lo, mine_hi = np.floor_divide(lo, self.block_size), np.floor_divide(hi, self.block_size)
        span = int(np.max(mine_hi - mine_lo)) + 1
        r = np.arange(span)
        offs = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
        blocks = (mine_lo[:, None, :] + offs[None]).reshape(-1, 3)
        self._dirty.append(np.unique(pack(blocks)))

    def update(self, obstacle_region: ObstacleRegion) -> int:
        """Recompute the blocks near the changes; returns the number of blocks recomputed.

        ``obstacle_region(lo_cell, shape)`` returns a bool array: True where a cell is an obstacle.
        """
        if not self._dirty:
            return 0
        dirty = unpack(np.unique(np.concatenate(self._dirty)))
        self._dirty = []
        affected = np.unique(pack((dirty[:, None, :] + self._offsets[None]).reshape(-1, 3)))
        affected = unpack(affected)
        zb = affected[:, 2]
        affected = affected[(zb >= self._z_blocks[0]) & (zb <= self._z_blocks[1])]
        if not len(affected):
            return 0
        B, R, T = self.block_size, self.radius_cells, self.tile_blocks
        tiles = np.floor_divide(affected, T)
        order = np.lexsort((tiles[:, 2], tiles[:, 1], tiles[:, 0]))
        affected, tiles = affected[order], tiles[order]
        starts = np.flatnonzero(np.any(np.diff(tiles, axis=0) != 0, axis=1)) + 1
        cap = np.float32(self.max_clearance_m)
        for group in np.split(affected, starts):
            b_lo, b_hi = group.min(axis=0), group.max(axis=0)
            lo = b_lo * B - R
            shape = (b_hi - b_lo + 1) * B + 2 * R
            obstacles = obstacle_region(lo, shape)
            if obstacles.any():
                distance = ndimage.distance_transform_edt(~obstacles, sampling=self.voxel_size_m)
                distance = np.minimum(distance, cap).astype(np.float32)
            else:
                distance = None
            keep, drop = [], []
            for b in group:
                if distance is None:
                    drop.append(b)
                    continue
                o = (b - b_lo) * B + R
                block = distance[o[0]:o[0] + B, o[1]:o[1] + B, o[2]:o[2] + B]
                if block.min() >= cap:
                    drop.append(b)
                else:
                    keep.append((b, block))
            if drop:
                self.store.remove_blocks(np.array(drop))
            if keep:
                slots = self.store.ensure_blocks(np.array([b for b, _ in keep]))
                pool = self.store.pool["distance"]
                for slot, (_, block) in zip(slots.tolist(), keep):
                    pool[slot] = block
        return len(affected)

    def distance_at_cells(self, cells: np.ndarray) -> np.ndarray:
        return self.store.get("distance", cells).astype(np.float64)

    def distance(self, points_m: np.ndarray) -> np.ndarray:
        """Trilinear interpolation of the field at world points (exact for distances to planes)."""
        g = np.asarray(points_m, dtype=np.float64).reshape(-1, 3) / self.voxel_size_m
        base = np.floor(g).astype(np.int64)
        frac = g - base
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)
        cells = (base[:, None, :] + corners[None]).reshape(-1, 3)
        values = self.distance_at_cells(cells).reshape(-1, 8)
        w = np.where(corners[None, :, :] == 1, frac[:, None, :], 1.0 - frac[:, None, :]).prod(axis=2)
        interpolated = np.minimum((values * w).sum(axis=1), self.max_clearance_m)
        # Keep the cap exact where no obstacle is near (the weights' sum may round below 1).
        return np.where(values.min(axis=1) >= np.float32(self.max_clearance_m), self.max_clearance_m, interpolated)

    @property
    def nbytes(self) -> int:
        return self.store.nbytes
