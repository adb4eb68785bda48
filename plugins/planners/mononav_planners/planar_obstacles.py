"""The occupied cells near the flight height, column by column, kept up to date where the map changed.

The route (:mod:`route`) needs, each time it is planned, the occupied cells of its box whose
height lies within ``reach`` of the flight height. ``map.occupied_points()`` lists every occupied
cell of the map, so reading them costs the map's size (x60 from 3e4 to 1e6 occupied cells in
``bench/bench_planners.py``). This cache keeps, for every map column (cell x, y) a bitmask of its
occupied cells over the map's obstacle band (``band_cells``; W 64-bit words), in tiles of
``tile_columns`` x ``tile_columns`` columns. A tile is computed from ``map.occupied_region`` the
first time a query reads it, and dropped as soon as the map's change log (the clearance field's
own dirty blocks, :class:`mononav_maps.clearance.ChangeLog`) names a block under it. Tiles no
query reads are never computed; the least recently read go beyond ``max_tiles``. A query therefore
costs the tiles of its box plus those changed since the last one, whatever the size of the map.

The cells a query returns are exactly those of ``occupied_points()`` in the box and the height
range (tested against it after random changes), so the route is the same as with the full scan.
Maps without ``watch_occupied`` (a test's point set, another project's backend) are read the old
way, through ``occupied_points()``.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from typing import Optional

import numpy as np

_CACHES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def supports(map_backend) -> bool:
    """True when the map reports its obstacle changes (the voxel maps of plugins/maps)."""
    return all(hasattr(map_backend, a) for a in ("watch_occupied", "occupied_changes", "occupied_region", "band_cells"))


def cache_for(map_backend) -> Optional["PlanarObstacles"]:
    """The map's cache (one per map object, shared by every planner asking), None when unsupported."""
    if not supports(map_backend):
        return None
    try:
        cache = _CACHES.get(map_backend)
    except TypeError:  # not weakly referenceable or not hashable: no cache
        return None
    if cache is None:
        cache = PlanarObstacles(map_backend)
        _CACHES[map_backend] = cache
    return cache


class PlanarObstacles:
    """Per map column, a bitmask of the occupied cells of the obstacle band (see the module doc).

    The cache keeps no reference to the map: each call passes it (the module's registry is keyed
    weakly by the map)."""

    def __init__(self, map_backend, tile_columns: int = 32, max_tiles: int = 1024):
        self.voxel_size_m = float(map_backend.voxel_size_m)
        self.z0, self.z1 = (int(z) for z in map_backend.band_cells)
        self.nz = self.z1 - self.z0 + 1
        self.words = max(1, -(-self.nz // 64))
        self.tile = int(tile_columns)
        self.max_tiles = int(max_tiles)
        self._log = map_backend.watch_occupied()
        self._tiles: "OrderedDict[tuple[int, int], np.ndarray]" = OrderedDict()
        self.tiles_computed = 0  # running total, for benchmarks and tests

    # -- keeping up with the map ----------------------------------------------------------------
    def _forget_changed(self, map_backend) -> None:
        keys, reset = map_backend.occupied_changes(self._log)
        if reset:
            self._tiles.clear()
            return
        if not len(keys) or not self._tiles:
            return
        from mononav_maps.blockstore import unpack  # the key layout of the map's own blocks

        B, T = self._log.block_size, self.tile
        xy = unpack(keys)[:, :2] * B
        # A block spans columns [b B, b B + B): the tiles of its first and last column (B <= T or not).
        lo, hi = np.floor_divide(xy, T), np.floor_divide(xy + B - 1, T)
        span = int((hi - lo).max()) + 1
        tiles = set()
        for dx in range(span):
            for dy in range(span):
                t = np.minimum(lo + (dx, dy), hi)
                tiles.update(map(tuple, np.unique(t, axis=0).tolist()))
        for t in tiles:
            self._tiles.pop(t, None)

    def _pack(self, region: np.ndarray) -> np.ndarray:
        """(X, Y, nz) bool -> (X, Y, W) uint64: bit k of word w is cell z0 + 64 w + k."""
        X, Y, _ = region.shape
        bits = np.packbits(region, axis=2, bitorder="little")  # (X, Y, ceil(nz / 8)) uint8
        out = np.zeros((X, Y, 8 * self.words), dtype=np.uint8)
        out[:, :, :bits.shape[2]] = bits
        return out.view("<u8")

    def _compute(self, map_backend, tiles: list[tuple[int, int]]) -> None:
        """Compute ``tiles`` (not cached): one region read over their bounding box when they fill
        at least half of it, else one per tile."""
        T = self.tile
        t = np.array(tiles, dtype=np.int64)
        lo, hi = t.min(axis=0), t.max(axis=0)
        if len(tiles) * 2 >= int(np.prod(hi - lo + 1)):
            shape = (hi - lo + 1) * T
            region = map_backend.occupied_region(np.array([lo[0] * T, lo[1] * T, self.z0]),
                                                 np.array([shape[0], shape[1], self.nz]))
            packed = self._pack(region)
            for tx, ty in tiles:
                ox, oy = (tx - lo[0]) * T, (ty - lo[1]) * T
                self._tiles[(tx, ty)] = packed[ox:ox + T, oy:oy + T].copy()
        else:
            for tx, ty in tiles:
                region = map_backend.occupied_region(np.array([tx * T, ty * T, self.z0]), np.array([T, T, self.nz]))
                self._tiles[(tx, ty)] = self._pack(region)
        self.tiles_computed += len(tiles)

    # -- queries ----------------------------------------------------------------------------------
    def z_mask(self, height_m: float, reach_m: float) -> np.ndarray:
        """(W,) uint64: the band's cells whose centre height lies within ``reach_m`` of ``height_m``
        (the same test, in the same floating point, as on ``occupied_points()``)."""
        z = np.arange(self.z0, self.z1 + 1)
        pick = np.abs(z.astype(np.float64) * self.voxel_size_m - height_m) <= reach_m
        return self._pack(pick[None, None, :])[0, 0]

    def columns(self, map_backend, lo_cells: np.ndarray, hi_cells: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """(K, 2) int64 columns (i, j), lo <= (i, j) <= hi, holding an occupied cell of ``mask``."""
        self._forget_changed(map_backend)
        T = self.tile
        lo = np.asarray(lo_cells, dtype=np.int64)
        hi = np.asarray(hi_cells, dtype=np.int64)
        if np.any(hi < lo) or not mask.any():
            return np.zeros((0, 2), dtype=np.int64)
        t_lo, t_hi = np.floor_divide(lo, T), np.floor_divide(hi, T)
        wanted = [(tx, ty) for tx in range(int(t_lo[0]), int(t_hi[0]) + 1) for ty in range(int(t_lo[1]), int(t_hi[1]) + 1)]
        missing = [t for t in wanted if t not in self._tiles]
        if missing:
            self._compute(map_backend, missing)
        nx, ny = int(t_hi[0] - t_lo[0] + 1) * T, int(t_hi[1] - t_lo[1] + 1) * T
        grid = np.empty((nx, ny, self.words), dtype=np.uint64)
        tiles = self._tiles
        for tx, ty in wanted:
            tiles.move_to_end((tx, ty))
            ox, oy = (tx - int(t_lo[0])) * T, (ty - int(t_lo[1])) * T
            grid[ox:ox + T, oy:oy + T] = tiles[(tx, ty)]
        while len(tiles) > max(self.max_tiles, 2 * len(wanted)):
            tiles.popitem(last=False)
        o = t_lo * T
        window = grid[lo[0] - o[0]:hi[0] - o[0] + 1, lo[1] - o[1]:hi[1] - o[1] + 1]
        hit = np.any(window & mask, axis=2)
        return np.argwhere(hit) + lo

    @property
    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in self._tiles.values()))
