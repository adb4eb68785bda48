"""Sparse voxel storage: a hash of fixed-size cubic blocks backed by pooled numpy arrays.

Cell ``(i, j, k)`` has its centre at ``(i, j, k) * voxel_size`` (the maps in this package all
use that convention, which is also where Open3D's VoxelBlockGrid samples its voxels). A block of
``B`` cells per side holds cells ``[b * B, (b + 1) * B)`` on each axis. Lookups go through a
Python dict from a packed block key to a slot of the pool, after de-duplicating the queried
blocks (``unique_keys``), so their cost depends on the number of distinct blocks touched, not on
the map size.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


def pack(coords: np.ndarray) -> np.ndarray:
    """(N, 3) integer coordinates (|c| < 2**20) -> (N,) int64 keys."""
    c = np.asarray(coords, dtype=np.int64).reshape(-1, 3) + _OFFSET
    return (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]


def pack_one(x: int, y: int, z: int) -> int:
    """:func:`pack` of one coordinate triple, without numpy overhead."""
    return ((int(x) + _OFFSET) << (2 * _BITS)) | ((int(y) + _OFFSET) << _BITS) | (int(z) + _OFFSET)


def unpack(keys: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack`."""
    k = np.asarray(keys, dtype=np.int64).reshape(-1)
    out = np.stack([(k >> (2 * _BITS)) & _MASK, (k >> _BITS) & _MASK, k & _MASK], axis=1)
    return out - _OFFSET


def cells_of_points(points_m: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """(N, 3) world points -> (N, 3) int64 indices of the cells containing them."""
    return np.floor(np.asarray(points_m, dtype=np.float64) / voxel_size_m + 0.5).astype(np.int64)


def unique_keys(coords: np.ndarray, dense_max: int = 1 << 22):
    """(N, 3) integer coordinates -> (distinct packed keys (U,), inverse (N,)) like
    ``np.unique(pack(coords), return_inverse=True)`` but, when the coordinates' box holds at most
    ``dense_max`` entries, through a byte grid over the box instead of a sort (the keys then come
    in the box's x-major order, not sorted)."""
    coords = np.asarray(coords, dtype=np.int64).reshape(-1, 3)
    if len(coords) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    lo = coords.min(axis=0)
    shape = coords.max(axis=0) - lo + 1
    size = int(shape[0]) * int(shape[1]) * int(shape[2])
    if size > dense_max:
        unique, inverse = np.unique(pack(coords), return_inverse=True)
        return unique, inverse.reshape(-1)
    c = coords - lo
    lin = (c[:, 0] * shape[1] + c[:, 1]) * shape[2] + c[:, 2]
    mark = np.zeros(size, dtype=bool)
    mark[lin] = True
    ulin = np.flatnonzero(mark)
    table = np.empty(size, dtype=np.int64)
    table[ulin] = np.arange(len(ulin))
    x, rest = np.divmod(ulin, shape[1] * shape[2])
    y, z = np.divmod(rest, shape[2])
    return pack(np.stack([x, y, z], axis=1) + lo), table[lin]


class BlockStore:
    """Blocks of ``block_size``^3 cells with named fields, each field a (capacity, B, B, B) pool.

    ``fields`` maps a name to ``(dtype, fill)``: the value of cells in blocks that do not exist.
    """

    def __init__(self, block_size: int, fields: dict, capacity: int = 64):
        self.block_size = int(block_size)
        self.fields = {name: (np.dtype(dt), fill) for name, (dt, fill) in fields.items()}
        self._slot_of: dict[int, int] = {}
        self._free: list[int] = []
        self._capacity = 0
        self._keys = np.zeros(0, dtype=np.int64)
        self.stamp = np.zeros(0, dtype=np.int64)  # last time each slot was written (eviction order)
        self.born = np.zeros(0, dtype=np.int64)  # time each slot's block was (re)created
        self.pool: dict[str, np.ndarray] = {}
        self._grow(max(1, capacity))

    # -- bookkeeping -------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._slot_of)

    @property
    def nbytes(self) -> int:
        """Bytes held by the pools (allocated capacity, not only the used blocks)."""
        return int(sum(a.nbytes for a in self.pool.values()) + self._keys.nbytes + self.stamp.nbytes)

    @property
    def block_bytes(self) -> int:
        B3 = self.block_size**3
        return int(sum(dt.itemsize for dt, _ in self.fields.values()) * B3)

    def _grow(self, capacity: int) -> None:
        B = self.block_size
        old = self._capacity
        for name, (dt, fill) in self.fields.items():
            new = np.full((capacity, B, B, B), fill, dtype=dt)
            if old:
                new[:old] = self.pool[name]
            self.pool[name] = new
        keys = np.zeros(capacity, dtype=np.int64)
        keys[:old] = self._keys
        stamp = np.zeros(capacity, dtype=np.int64)
        stamp[:old] = self.stamp
        born = np.zeros(capacity, dtype=np.int64)
        born[:old] = self.born
        self._keys, self.stamp, self.born = keys, stamp, born
        self._free.extend(range(capacity - 1, old - 1, -1))
        self._capacity = capacity

    def block_coords(self) -> np.ndarray:
        """(M, 3) int64 coordinates of the existing blocks."""
        if not self._slot_of:
            return np.zeros((0, 3), dtype=np.int64)
        return unpack(np.fromiter(self._slot_of.keys(), dtype=np.int64, count=len(self._slot_of)))

    def coords_of_slots(self, slots: np.ndarray) -> np.ndarray:
        return unpack(self._keys[np.asarray(slots, dtype=np.int64)])

    def slots_of_blocks(self, block_coords: np.ndarray) -> np.ndarray:
        keys = pack(block_coords)
        get = self._slot_of.get
        return np.fromiter((get(k, -1) for k in keys.tolist()), dtype=np.int64, count=len(keys))

    def _create(self, keys: Iterable[int], stamp: int | None = None) -> None:
        keys = list(keys)
        need = len(keys) - len(self._free)
        if need > 0:
            self._grow(max(self._capacity + self._capacity // 2, self._capacity + need))  # x1.5: less slack than doubling
        for k in keys:
            slot = self._free.pop()
            self._slot_of[k] = slot
            self._keys[slot] = k
            self.born[slot] = 0 if stamp is None else stamp

    def split(self, cells: np.ndarray):
        """(N, 3) cells -> (block coords (N, 3), local coords (N, 3))."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        blocks = np.floor_divide(cells, self.block_size)
        return blocks, cells - blocks * self.block_size

    def locate(self, cells: np.ndarray, create: bool = False, stamp: int | None = None):
        """(N, 3) cells -> (slots (N,) with -1 where the block is missing, local (N, 3))."""
        blocks, local = self.split(cells)
        if len(blocks) == 0:
            return np.zeros(0, dtype=np.int64), local
        unique, inverse = unique_keys(blocks)
        get = self._slot_of.get
        if create:
            missing = [k for k in unique.tolist() if k not in self._slot_of]
            if missing:
                self._create(missing, stamp)
        slots_u = np.fromiter((get(k, -1) for k in unique.tolist()), dtype=np.int64, count=len(unique))
        if stamp is not None:
            self.stamp[slots_u[slots_u >= 0]] = stamp
        return slots_u[inverse.reshape(-1)], local

    def get(self, name: str, cells: np.ndarray) -> np.ndarray:
        dt, fill = self.fields[name]
        if len(cells) == 1:  # one-point queries (a sampling planner's): skip the vectorised bookkeeping
            x, y, z = (int(v) for v in cells[0])
            B = self.block_size
            slot = self._slot_of.get(pack_one(x // B, y // B, z // B))
            value = fill if slot is None else self.pool[name][slot, x % B, y % B, z % B]
            return np.array([value], dtype=dt)
        slots, local = self.locate(cells)
        out = np.full(len(slots), fill, dtype=dt)
        ok = slots >= 0
        out[ok] = self.pool[name][slots[ok], local[ok, 0], local[ok, 1], local[ok, 2]]
        return out

    def missing_blocks(self, cells: np.ndarray) -> np.ndarray:
        """(K, 3) coordinates of the distinct blocks of ``cells`` that do not exist yet."""
        blocks, _ = self.split(cells)
        keys, _ = unique_keys(blocks)
        missing = [k for k in keys.tolist() if k not in self._slot_of]
        return unpack(np.array(missing, dtype=np.int64))

    def oldest_blocks(self, count: int, keep: np.ndarray) -> np.ndarray:
        """The ``count`` least recently written blocks, never those in ``keep`` (block coords)."""
        coords = self.block_coords()
        if not len(coords) or count <= 0:
            return np.zeros((0, 3), dtype=np.int64)
        protected = np.isin(pack(coords), pack(keep)) if len(keep) else np.zeros(len(coords), bool)
        candidates = np.flatnonzero(~protected)
        stamps = self.stamp[self.slots_of_blocks(coords[candidates])]
        order = candidates[np.argsort(stamps, kind="stable")]
        return coords[order[:count]]

    def block(self, name: str, block_coord) -> np.ndarray | None:
        slot = self._slot_of.get(int(pack(np.asarray(block_coord).reshape(1, 3))[0]))
        return None if slot is None else self.pool[name][slot]

    def has_block(self, key: int) -> bool:
        return key in self._slot_of

    def ensure_keys(self, keys: np.ndarray, stamp: int | None = None) -> np.ndarray:
        """Slots of the blocks with packed ``keys`` (distinct), created where missing."""
        klist = keys.tolist()
        missing = [k for k in klist if k not in self._slot_of]
        if missing:
            self._create(missing, stamp)
        get = self._slot_of.__getitem__
        slots = np.fromiter((get(k) for k in klist), dtype=np.int64, count=len(klist))
        if stamp is not None:
            self.stamp[slots] = stamp
        return slots

    def ensure_blocks(self, block_coords: np.ndarray, stamp: int | None = None) -> np.ndarray:
        """Create the blocks that are missing; returns their slots."""
        keys = pack(block_coords)
        missing = [k for k in dict.fromkeys(keys.tolist()) if k not in self._slot_of]
        if missing:
            self._create(missing, stamp)
        slots = self.slots_of_blocks(block_coords)
        if stamp is not None:
            self.stamp[slots] = stamp
        return slots

    def remove_blocks(self, block_coords: np.ndarray) -> None:
        for k in pack(block_coords).tolist():
            slot = self._slot_of.pop(k, None)
            if slot is None:
                continue
            for name, (dt, fill) in self.fields.items():
                self.pool[name][slot] = fill
            self.stamp[slot] = 0
            self.born[slot] = 0
            self._free.append(slot)

    def region(self, name: str, lo_cell, shape) -> np.ndarray:
        """Dense copy of field ``name`` over cells ``[lo, lo + shape)``."""
        lo = np.asarray(lo_cell, dtype=np.int64)
        shape = np.asarray(shape, dtype=np.int64)
        dt, fill = self.fields[name]
        out = np.full(tuple(shape), fill, dtype=dt)
        B = self.block_size
        b_lo = np.floor_divide(lo, B)
        b_hi = np.floor_divide(lo + shape - 1, B)
        pool = self.pool[name]
        get = self._slot_of.get
        for bx in range(b_lo[0], b_hi[0] + 1):
            x0 = max(bx * B, lo[0]); x1 = min((bx + 1) * B, lo[0] + shape[0])
            for by in range(b_lo[1], b_hi[1] + 1):
                y0 = max(by * B, lo[1]); y1 = min((by + 1) * B, lo[1] + shape[1])
                for bz in range(b_lo[2], b_hi[2] + 1):
                    slot = get(pack_one(bx, by, bz))
                    if slot is None:
                        continue
                    z0 = max(bz * B, lo[2]); z1 = min((bz + 1) * B, lo[2] + shape[2])
                    out[x0 - lo[0]:x1 - lo[0], y0 - lo[1]:y1 - lo[1], z0 - lo[2]:z1 - lo[2]] = pool[slot][
                        x0 - bx * B:x1 - bx * B, y0 - by * B:y1 - by * B, z0 - bz * B:z1 - bz * B]
        return out

    def nonzero_cells(self, name: str, predicate=None) -> np.ndarray:
        """(K, 3) cells of existing blocks where ``predicate(values)`` (default: != fill) holds."""
        if not self._slot_of:
            return np.zeros((0, 3), dtype=np.int64)
        coords = self.block_coords()
        slots = self.slots_of_blocks(coords)
        values = self.pool[name][slots]
        mask = predicate(values) if predicate is not None else values != self.fields[name][1]
        b, x, y, z = np.nonzero(mask)
        return coords[b] * self.block_size + np.stack([x, y, z], axis=1)

    # -- files --------------------------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict:
        coords = self.block_coords()
        slots = self.slots_of_blocks(coords)
        out = {f"{prefix}coords": coords, f"{prefix}stamp": self.stamp[slots], f"{prefix}born": self.born[slots]}
        for name in self.fields:
            out[f"{prefix}{name}"] = self.pool[name][slots]
        return out

    def load_arrays(self, data, prefix: str) -> None:
        coords = np.asarray(data[f"{prefix}coords"], dtype=np.int64).reshape(-1, 3)
        slots = self.ensure_blocks(coords)
        self.stamp[slots] = data[f"{prefix}stamp"]
        self.born[slots] = data[f"{prefix}born"]
        for name in self.fields:
            self.pool[name][slots] = data[f"{prefix}{name}"]
