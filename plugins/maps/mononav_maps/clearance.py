"""Capped Euclidean distance field, brought up to date lazily and locally, block by block.

The field stores, for every cell near an obstacle, the distance (m) from the cell centre to the
nearest obstacle cell centre, capped at ``max_clearance_m``. Backends report the cells whose
obstacle state changed (``mark_dirty``, cheap: packed int64 block keys). Every field block within
``max_clearance_m`` of a change becomes *stale*; nothing is computed then. A query refreshes only
the stale blocks that its points read (the blocks of the 8 trilinear corners), with one exact
distance transform per box of such blocks plus a margin of ``radius_cells``, and stores every
stale block of the box (all of them are complete, not only the ones asked for). Stale blocks far
from every query are never computed. So the cost of a query depends on what changed near it, and
a clean query is a few hash lookups, whatever the size of the map.

The transform is exact and separable: a 2D Euclidean transform of each z slice (OpenCV's exact
``DIST_MASK_PRECISE``, Felzenszwalb & Huttenlocher 2012) over the box with its xy margin, then the
z pass ``d2(z) = min_s d2_xy(s) + (z - s)^2`` for the target cells only. Squared distances are
integers in cell units, so the result equals a full-map EDT (tested against scipy).

Queries between cell centres return a *lower bound* of the distance to the obstacle cell centres,
never more (planners compare it with ``>=``): trilinear interpolation of a distance field reads up
to 0.26 cell above the exact distance (at a cube centre next to an obstacle corner). See
:meth:`ClearanceField.distance`; the field therefore stores distances one cell past the cap.
"""

from __future__ import annotations

import math
import weakref
from typing import Callable

import cv2
import numpy as np
from scipy import ndimage

from .blockstore import BlockStore, pack, unpack

ObstacleRegion = Callable[[np.ndarray, np.ndarray], np.ndarray]

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)

# Trilinear interpolation of the distance to one lattice point overshoots the exact distance by at
# most K * sum_k f_k (1 - f_k) cells at fractional position f in a cell, K = 1 - 1/sqrt(3): the
# supremum is reached next to a corner source along the cube diagonal (first order: the
# interpolation grows as f . (1, 1, 1), the distance as |f|). Farther sources overshoot less: the
# tensor-product interpolation error is <= sum_k f_k (1 - f_k) h^2 / 2 * max |d2f/dx_k^2| and
# |x - o| has second derivatives <= 1 / r, r the source's distance to the cell. The interpolation of
# a minimum of such distances overshoots the minimum by no more than the nearest source's overshoot,
# so both terms bound the field's interpolation error (checked numerically over sources within 4
# cells and random points, and against brute force in the tests).
_INTERPOLATION_OVERSHOOT = 1.0 - 1.0 / math.sqrt(3.0)


class ChangeLog:
    """The field blocks whose obstacle cells may have changed since the last :meth:`take`: for a
    cache kept beside the field (the horizon route's planar obstacles) that must be brought up to
    date where, and only where, the field itself is. The field holds its logs weakly."""

    def __init__(self, block_size: int):
        self.block_size = int(block_size)
        self._keys: list[np.ndarray] = []
        self._reset = False

    def _add(self, keys: np.ndarray) -> None:
        self._keys.append(keys)
        if len(self._keys) > 64:  # nobody reads for a while: keep the distinct keys only
            self._keys = [np.unique(np.concatenate(self._keys))]

    def take(self) -> tuple[np.ndarray, bool]:
        """(distinct packed keys of the changed blocks, reset) since the last call; ``reset``: the
        whole field was replaced (a file loaded), so every cached value is out of date."""
        keys = np.unique(np.concatenate(self._keys)) if self._keys else np.zeros(0, dtype=np.int64)
        reset, self._keys, self._reset = self._reset, [], False
        return keys, reset


class ClearanceField:
    """Distance to the nearest obstacle, capped, stored sparsely (blocks without any obstacle
    within the cap are not stored and read as the cap).

    ``z_cells``: inclusive range of cell z indices that can hold obstacles (the height band);
    blocks farther than the cap from it are never stale nor stored.
    ``obstacle_region(lo_cell, shape)`` returns a bool array (x, y, z): True where a cell is an
    obstacle; the field calls it when it refreshes blocks.
    """

    def __init__(self, voxel_size_m: float, max_clearance_m: float, z_cells: tuple[int, int],
                 obstacle_region: ObstacleRegion, block_size: int = 8, tile_blocks: int = 16):
        self.voxel_size_m = float(voxel_size_m)
        self.max_clearance_m = float(max_clearance_m)
        # Stored distances run one cell past the cap, so that a point whose eight corners are all
        # at the stored cap is provably beyond the reported cap (Lipschitz: -0.87 cell at most).
        self.field_cap_m = self.max_clearance_m + self.voxel_size_m
        self.radius_cells = int(math.ceil(self.field_cap_m / voxel_size_m - 1e-9))
        self.block_size = int(block_size)
        self.tile_blocks = int(tile_blocks)
        self.z_cells = (int(z_cells[0]), int(z_cells[1]))
        self._obstacle_region = obstacle_region
        B, R = self.block_size, self.radius_cells
        self._z_blocks = ((self.z_cells[0] - R) // B, (self.z_cells[1] + R) // B)
        self.store = BlockStore(B, {"distance": (np.float32, np.float32(self.field_cap_m))})
        self._changed: list[np.ndarray] = []  # packed keys of field blocks holding changed cells
        self._stale = np.zeros(0, dtype=np.int64)  # sorted packed keys of out-of-date field blocks
        self._reach = self._reach_mask()
        self.blocks_computed = 0  # running total, for benchmarks and tests
        self._logs: "weakref.WeakSet[ChangeLog]" = weakref.WeakSet()

    def watch(self) -> ChangeLog:
        """A log that receives, from now on, every block this field is told has changed."""
        log = ChangeLog(self.block_size)
        self._logs.add(log)
        return log

    def _note_changed(self, keys: np.ndarray) -> None:
        self._changed.append(keys)
        for log in self._logs:
            log._add(keys)

    def _reach_mask(self) -> np.ndarray:
        """Block offsets whose cells can be within the cap of a cell of the centre block."""
        B = self.block_size
        m = int(math.ceil(self.radius_cells / B))
        d = np.abs(np.arange(-m, m + 1))
        gap = np.where(d == 0, 0, (d - 1) * B + 1)  # nearest cell distance along one axis
        g2 = gap[:, None, None] ** 2 + gap[None, :, None] ** 2 + gap[None, None, :] ** 2
        return g2 * self.voxel_size_m**2 < self.field_cap_m**2

    # -- change tracking ---------------------------------------------------------------------------
    @property
    def pending(self) -> bool:
        """True when some blocks are out of date (a query may have to compute)."""
        return bool(self._changed) or len(self._stale) > 0

    def mark_dirty(self, cells: np.ndarray) -> None:
        """Cells whose obstacle state may have changed."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        if len(cells):
            self._note_changed(np.unique(pack(np.floor_divide(cells, self.block_size))))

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
        self._note_changed(np.unique(pack(blocks)))

    def stale_blocks(self) -> np.ndarray:
        """Sorted packed keys of the blocks a query would have to recompute."""
        self._spread_changes()
        return self._stale

    def _spread_changes(self) -> None:
        """Turn the changed blocks into stale blocks: all those within reach (a dilation)."""
        if not self._changed:
            return
        changed = unpack(np.unique(np.concatenate(self._changed)))
        self._changed = []
        reach = self._reach
        m = reach.shape[0] // 2
        lo, hi = changed.min(axis=0) - m, changed.max(axis=0) + m
        shape = hi - lo + 1
        if int(np.prod(shape)) <= 4_000_000:
            grid = np.zeros(tuple(shape), dtype=bool)
            grid[tuple((changed - lo).T)] = True
            grid = ndimage.binary_dilation(grid, structure=reach)
            stale = np.argwhere(grid) + lo
        else:  # changes spread over a huge box: dilate block by block instead
            offsets = np.argwhere(reach) - m
            stale = unpack(np.unique(np.concatenate(
                [pack((c[:, None, :] + offsets[None]).reshape(-1, 3)) for c in np.array_split(changed, max(1, len(changed) // 2000))])))
        zb = stale[:, 2]
        stale = stale[(zb >= self._z_blocks[0]) & (zb <= self._z_blocks[1])]
        self._stale = np.union1d(self._stale, pack(stale))

    # -- refreshing ----------------------------------------------------------------------------------
    def refresh_all(self) -> int:
        """Bring every stale block up to date (tiles of ``tile_blocks``^3); returns blocks computed."""
        stale = self.stale_blocks()
        if not len(stale):
            return 0
        coords = unpack(stale)
        tiles = np.floor_divide(coords, self.tile_blocks)
        order = np.lexsort((tiles[:, 2], tiles[:, 1], tiles[:, 0]))
        coords, tiles = coords[order], tiles[order]
        starts = np.flatnonzero(np.any(np.diff(tiles, axis=0) != 0, axis=1)) + 1
        return sum(self._refresh(group) for group in np.split(coords, starts))

    def refresh_for_cells(self, cells: np.ndarray) -> int:
        """Bring the stale blocks holding ``cells`` up to date; returns blocks computed."""
        stale = self.stale_blocks()
        if not len(stale) or not len(cells):
            return 0
        keys = np.unique(pack(np.floor_divide(cells, self.block_size)))
        pos = np.minimum(np.searchsorted(stale, keys), len(stale) - 1)
        needed = keys[stale[pos] == keys]
        if not len(needed):
            return 0
        return self._refresh(unpack(needed))

    def _refresh(self, needed: np.ndarray) -> int:
        return sum(self._refresh_box(lo, hi) for lo, hi in self._boxes(needed))

    def _box_cost(self, lo: np.ndarray, hi: np.ndarray) -> float:
        """Cells the xy transform visits for blocks [lo, hi] (what a box costs, roughly)."""
        B, R = self.block_size, self.radius_cells
        n = (hi - lo + 1) * B
        z0 = max(int(lo[2]) * B - R, self.z_cells[0])
        z1 = min(int(hi[2] + 1) * B + R, self.z_cells[1] + 1)
        return float((n[0] + 2 * R) * (n[1] + 2 * R) * max(z1 - z0, 1))

    def _boxes(self, coords: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Split a set of blocks into boxes when separate transforms are cheaper than one."""
        lo, hi = coords.min(axis=0), coords.max(axis=0)
        whole = [(lo, hi)]
        if int(np.prod(hi - lo + 1)) <= 2 * len(coords):
            return whole  # at least half full: the margins make any split dearer
        axis = int(np.argmax(hi - lo))
        values = np.unique(coords[:, axis])
        gaps = np.diff(values)
        cut = values[int(np.argmax(gaps))] if gaps.max() > 1 else (int(lo[axis]) + int(hi[axis])) // 2
        left = coords[:, axis] <= cut
        parts = self._boxes(coords[left]) + self._boxes(coords[~left])
        if sum(self._box_cost(a, b) for a, b in parts) < self._box_cost(lo, hi):
            return parts
        return whole

    def _refresh_box(self, b_lo: np.ndarray, b_hi: np.ndarray) -> int:
        """Recompute the stale blocks of the box of blocks [b_lo, b_hi]; returns their number."""
        B = self.block_size
        axes = [np.arange(b_lo[i], b_hi[i] + 1) for i in range(3)]
        box = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        keys = pack(box)
        stale = self._stale
        pos = np.minimum(np.searchsorted(stale, keys), max(len(stale) - 1, 0))
        is_stale = stale[pos] == keys if len(stale) else np.zeros(len(keys), bool)
        if not is_stale.any():
            return 0
        distance = self._box_distances(b_lo * B, (b_hi - b_lo + 1) * B)
        cap = np.float32(self.field_cap_m)
        keep, drop = [], []
        for b in box[is_stale]:
            o = (b - b_lo) * B
            block = distance[o[0]:o[0] + B, o[1]:o[1] + B, o[2]:o[2] + B] if distance is not None else None
            if block is None or block.min() >= cap:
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
        self._stale = np.setdiff1d(stale, keys[is_stale], assume_unique=True)
        self.blocks_computed += int(is_stale.sum())
        return int(is_stale.sum())

    def _box_distances(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray | None:
        """(X, Y, Z) float32 capped distances of cells [lo, lo + shape) (None: all at the cap)."""
        R = self.radius_cells
        X, Y, Z = (int(s) for s in shape)
        # Source slices: the target's z range plus the radius, only where obstacles can be.
        s0 = max(int(lo[2]) - R, self.z_cells[0])
        s1 = min(int(lo[2]) + Z + R, self.z_cells[1] + 1)
        if s1 <= s0:
            return None
        region_lo = np.array([lo[0] - R, lo[1] - R, s0], dtype=np.int64)
        obstacles = self._obstacle_region(region_lo, np.array([X + 2 * R, Y + 2 * R, s1 - s0]))
        slices = np.flatnonzero(obstacles.any(axis=(0, 1)))
        if not len(slices):
            return None
        # Slices with obstacles, z-major and stacked along x into one image: each slice keeps its
        # R-cell margin, so what leaks from a neighbour slice is beyond R cells, hence beyond the cap.
        free = np.ascontiguousarray(np.logical_not(obstacles[:, :, slices]).transpose(2, 0, 1))
        n, W, H = free.shape
        d = cv2.distanceTransform(free.reshape(n * W, H).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d = d.reshape(n, W, H)[:, R:R + X, R:R + Y]
        far = (R + 1) ** 2  # any squared distance from here on is beyond the cap
        d2_xy = np.minimum(np.rint(d.astype(np.float64) ** 2), far).astype(np.int32)
        # z pass: the squared distance of target slice t is min over source slices s of
        # d2_xy[s] + (z_s - z_t)^2, for |z_s - z_t| <= R.
        z_src = slices + s0
        best = np.full((Z, X, Y), far, dtype=np.int32)
        for t in range(Z):
            z_t = int(lo[2]) + t
            near = np.flatnonzero(np.abs(z_src - z_t) <= R)
            out = best[t]
            for i in near.tolist():
                np.minimum(out, d2_xy[i] + np.int32((z_src[i] - z_t) ** 2), out=out)
        cap = self.field_cap_m
        distance = np.minimum(np.sqrt(best.astype(np.float64)) * self.voxel_size_m, cap).astype(np.float32)
        return distance.transpose(1, 2, 0)

    # -- queries -------------------------------------------------------------------------------------
    def _stored_at_cells(self, cells: np.ndarray) -> np.ndarray:
        """Stored distances (capped at ``field_cap_m``, one cell past the reported cap)."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        self.refresh_for_cells(cells)
        return self.store.get("distance", cells).astype(np.float64)

    def distance_at_cells(self, cells: np.ndarray) -> np.ndarray:
        """Exact distances from cell centres to the nearest obstacle cell centre, capped."""
        return np.minimum(self._stored_at_cells(cells), self.max_clearance_m)

    def distance(self, points_m: np.ndarray) -> np.ndarray:
        """A lower bound of the distance from world points to the nearest obstacle cell centre,
        capped at ``max_clearance_m``; exact at cell centres, within 0.3 cell of exact near an
        obstacle and within a few mm half a metre away (5 cm cells).

        The larger of two bounds, both <= the exact distance d(p):
        - the Lipschitz bound L = max_i d(c_i) - |p - c_i| over the eight corners c_i;
        - trilinear interpolation minus its worst overshoot at this position in the cell
          (``_INTERPOLATION_OVERSHOOT``, or the curvature term once L shows the nearest obstacle
          is more than a cell diagonal away, whichever is smaller).
        Where every corner is at the stored cap (a cell past the reported one) both exceed the cap.
        """
        v = self.voxel_size_m
        g = np.asarray(points_m, dtype=np.float64).reshape(-1, 3) / v
        base = np.floor(g).astype(np.int64)
        frac = g - base
        cells = (base[:, None, :] + _CORNERS[None]).reshape(-1, 3)
        values = self._stored_at_cells(cells).reshape(-1, 8)
        corner_offsets_m = np.linalg.norm(frac[:, None, :] - _CORNERS[None, :, :], axis=2) * v
        lipschitz = (values - corner_offsets_m).max(axis=1)
        # The nearest obstacle is at least lipschitz - (cell diagonal) from every point of the cell.
        r_min_m = lipschitz - math.sqrt(3.0) * v
        with np.errstate(divide="ignore", invalid="ignore"):
            curvature = np.where(r_min_m > 0, 0.5 * v / r_min_m, np.inf)
        coefficient = np.minimum(curvature, _INTERPOLATION_OVERSHOOT)
        w = np.where(_CORNERS[None, :, :] == 1, frac[:, None, :], 1.0 - frac[:, None, :]).prod(axis=2)
        spread = (frac * (1.0 - frac)).sum(axis=1)
        interpolated = (values * w).sum(axis=1) - coefficient * spread * v
        # float32 storage rounds a stored distance by up to half an ulp: take that off too.
        rounding_m = 2.0 * float(np.finfo(np.float32).eps) * self.field_cap_m
        bound = np.maximum(interpolated, lipschitz) - rounding_m
        return np.clip(bound, 0.0, self.max_clearance_m)

    # -- files and figures -----------------------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict:
        out = self.store.to_arrays(prefix)
        out[f"{prefix}stale"] = self.stale_blocks().copy()
        return out

    def load_arrays(self, data, prefix: str) -> None:
        """Restore :meth:`to_arrays`; files written before the field was lazy have no stale set."""
        self.store.load_arrays(data, prefix)
        key = f"{prefix}stale"
        self._stale = np.unique(np.asarray(data[key], dtype=np.int64)) if key in data else np.zeros(0, np.int64)
        self._changed = []
        for log in self._logs:
            log._reset = True

    @property
    def nbytes(self) -> int:
        return int(self.store.nbytes + self._stale.nbytes)
