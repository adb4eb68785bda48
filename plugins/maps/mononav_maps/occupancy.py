"""A 3D probabilistic occupancy grid (log-odds, clamped) with free-space carving.

Each frame casts rays through every ``ray_stride_px``-th pixel: the cell at the measured depth
gets the hit update, the cells the ray crosses before it the miss update, and cells no ray
reached stay unknown. Log-odds are stored as integers in units of 1/1000 so that the sliding
window can subtract a frame's contribution exactly. Defaults of the hit/miss/clamp
probabilities are OctoMap's (Hornung et al., Autonomous Robots 2013): 0.7, 0.4, 0.12, 0.97.

Storage: without a window a cell is one int16 (the clamped log-odds; -32768 marks a cell never
observed), 1 KiB per block of 8^3 cells; a window keeps int32 sums and int32 observation counts.
How a frame's cells are found quickly (coarse carving, de-duplication without sorting) is in
``rays``.

Sliding window (``window_frames: N``): each frame's hit and free cells are kept; when a frame
leaves the window its updates are subtracted (cost: one frame's cells, memory: N frames' cells).
Without a window, clamping is applied at every update (OctoMap's rule, so the map can change
its mind); with a window, the exact window sum is kept and clamped when read, which gives the
same occupied/free decision since the threshold lies inside the clamp range.
"""

from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from pydantic import Field, model_validator

from mononav_core.interfaces import Context
from mononav_core.plyio import write_ply_points

from .base import VoxelMap, VoxelMapParams
from .blockstore import BlockStore, cells_of_points, pack, unique_keys, unpack
from .inputs import check_frame
from .npzfile import load_npz, save_npz
from .octomap_bt import write_bt
from .plymesh import height_colors, write_cubes_ply
from .rays import hit_and_free_cells

_SCALE = 1000  # log-odds units per stored integer
_FORMAT = "mononav-occupancy-v2"
_FORMAT_V1 = "mononav-occupancy-v1"  # int32 log-odds + int32 count whatever the window; still loads
_UNKNOWN = np.int16(-32768)  # without a window: the log-odds value of a cell never observed
_BLOCK = 8
_SHIFT = 3  # log2(_BLOCK): cell >> _SHIFT is its block, cell & 7 its place in it (floor division for negatives too)


def _logodds(p: float) -> int:
    return int(round(math.log(p / (1.0 - p)) * _SCALE))


class MapFullError(RuntimeError):
    """The map reached its configured block limit and its policy is ``on_full: error``."""


class OccupancyParams(VoxelMapParams):
    ray_stride_px: int = Field(8, ge=1, le=64, description="cast a ray through every n-th pixel in x and y")
    hit_probability: float = Field(0.7, gt=0.5, lt=1.0)
    miss_probability: float = Field(0.4, gt=0.0, lt=0.5)
    clamp_min_probability: float = Field(0.12, gt=0.0, lt=0.5)
    clamp_max_probability: float = Field(0.97, gt=0.5, lt=1.0)
    occupied_probability: float = Field(0.5, gt=0.0, lt=1.0, description="a cell is occupied above this")
    max_blocks: int = Field(50000, ge=1, description=f"memory limit in blocks of {_BLOCK}^3 cells (1 KiB each; 4 KiB with a window)")
    on_full: Literal["evict", "error"] = Field("evict", description="at max_blocks: drop the least recently seen blocks, or raise")
    coarse_carving: bool = Field(
        True, description="where rays are denser than cells, carve with one ray per tile of rays (a subset of the exact "
        "rule's free cells, never more; false: every ray carves its whole length)")

    @model_validator(mode="after")
    def _check_probabilities(self):
        if not self.clamp_min_probability < self.occupied_probability < self.clamp_max_probability:
            raise ValueError("occupied_probability must lie between clamp_min_probability and clamp_max_probability")
        return self


class OccupancyMap(VoxelMap[OccupancyParams]):
    """Probabilistic occupancy with explored/unexplored space; see the module docstring."""

    Params = OccupancyParams

    def __init__(self, params: Optional[OccupancyParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        self._l_hit = _logodds(p.hit_probability)
        self._l_miss = _logodds(p.miss_probability)
        self._l_min = _logodds(p.clamp_min_probability)
        self._l_max = _logodds(p.clamp_max_probability)
        self._l_occ = _logodds(p.occupied_probability)
        # Without a window a cell is one int16 (clamped log-odds fit; _UNKNOWN marks unobserved
        # cells): 2 bytes. A window keeps exact sums and observation counts: 2 x int32.
        self._windowed = p.window_frames is not None
        fields = ({"logodds": (np.int32, 0), "count": (np.int32, 0)} if self._windowed
                  else {"logodds": (np.int16, _UNKNOWN)})
        self._store = BlockStore(_BLOCK, fields)
        self._window: deque = deque()  # (frame index, hit keys, free keys)
        self._ray_cache: dict = {}  # (camera, stride) -> its subsampled unit rays (cameras are rebuilt per frame)
        self._evicted_blocks = 0  # blocks dropped at max_blocks (stats: a long flight may lose old space)

    # -- integration ------------------------------------------------------------------------------
    def integrate(self, depth, T_world_camera, color=None) -> None:
        frame = check_frame(depth, T_world_camera, color, self.params.depth_max_m)
        hit_cells, free_cells = hit_and_free_cells(frame, self.params.ray_stride_px, self.voxel_size_m,
                                                   coarse=self.params.coarse_carving, ray_cache=self._ray_cache)
        cells = np.concatenate([hit_cells, free_cells])
        blocks = unique_keys(cells >> _SHIFT)  # one pass over the cells' blocks, for room and slots
        self._make_room(blocks[0])  # may raise MapFullError before anything changed
        index = self._frames_integrated + 1
        delta = np.full(len(cells), self._l_miss, dtype=np.int32)
        delta[:len(hit_cells)] = self._l_hit
        self._apply(cells, delta, +1, index, born_before=None, blocks=blocks)
        self._frames_integrated = index
        self._remember_recent(frame)
        if self.params.window_frames is not None:
            self._window.append((index, pack(hit_cells), pack(free_cells)))
            while len(self._window) > self.params.window_frames:
                old_index, old_hits, old_free = self._window.popleft()
                old_cells = unpack(np.concatenate([old_hits, old_free]))
                old_delta = np.concatenate([np.full(len(old_hits), self._l_hit), np.full(len(old_free), self._l_miss)])
                self._apply(old_cells, -old_delta.astype(np.int32), -1, None, born_before=old_index)

    def _make_room(self, block_keys: np.ndarray) -> None:
        """Evict (or refuse) before a frame whose cells lie in the blocks ``block_keys`` (packed, distinct)."""
        have = self._store.has_block
        n_missing = sum(1 for k in block_keys.tolist() if not have(k))
        excess = len(self._store) + n_missing - self.params.max_blocks
        if excess <= 0:
            return
        if self.params.on_full == "error" or n_missing > self.params.max_blocks:
            raise MapFullError(
                f"occupancy map full: {len(self._store)} blocks + {n_missing} new > max_blocks "
                f"{self.params.max_blocks} (raise map max_blocks or set on_full: evict)"
            )
        victims = self._store.oldest_blocks(excess, unpack(block_keys))
        self._field.mark_dirty_blocks(victims, _BLOCK)
        self._store.remove_blocks(victims)
        self._evicted_blocks += len(victims)

    def _apply(self, cells, delta, count_delta, stamp, born_before, blocks=None) -> None:
        """Add ``delta`` log-odds and ``count_delta`` observations to ``cells`` (unique);
        ``blocks``: their ``unique_keys(cells >> _SHIFT)`` when the caller has it."""
        if not len(cells):
            return
        store = self._store
        if count_delta > 0:
            keys, inverse = blocks if blocks is not None else unique_keys(cells >> _SHIFT)
            slots = store.ensure_keys(keys, stamp=stamp)[inverse]
        else:
            # Removing an old frame: skip blocks evicted (and maybe re-created) since it was added.
            slots, _ = store.locate(cells)
            keep = slots >= 0
            keep[keep] = store.born[slots[keep]] <= born_before
            slots, cells, delta = slots[keep], cells[keep], delta[keep]
        lo_flat = store.pool["logodds"].reshape(-1)  # a view: flat indices are cheaper
        local = cells & (_BLOCK - 1)
        idx = (slots << (3 * _SHIFT)) | (local[:, 0] << (2 * _SHIFT)) | (local[:, 1] << _SHIFT) | local[:, 2]
        old_l = lo_flat[idx]
        if self._windowed:
            n_pool = store.pool["count"]
            n_flat = n_pool.reshape(-1)
            old_n = n_flat[idx]
            new_l = old_l + delta  # the exact window sum, clamped when read
            new_n = np.maximum(old_n + count_delta, 0)
            lo_flat[idx], n_flat[idx] = new_l, new_n
            was_known, is_known = old_n > 0, new_n > 0
        else:
            was_known = old_l != _UNKNOWN
            new_l = np.where(was_known, old_l, 0).astype(np.int32) + delta
            np.clip(new_l, self._l_min, self._l_max, out=new_l)
            lo_flat[idx] = new_l
            is_known = True
        changed = (was_known & (old_l > self._l_occ)) != (is_known & (new_l > self._l_occ))
        if self.unknown_policy == "occupied":
            changed |= was_known != is_known
        changed &= self._in_band(cells)
        self._field.mark_dirty(cells[changed])
        if count_delta < 0:
            touched = np.unique(slots)
            empty = n_pool[touched].reshape(len(touched), -1).max(axis=1) == 0
            if empty.any():
                store.remove_blocks(store.coords_of_slots(touched[empty]))

    def _states(self, logodds: np.ndarray, get_count) -> tuple[np.ndarray, np.ndarray]:
        """(known, occupied) of stored values; ``get_count()`` reads the counts (window only)."""
        known = (get_count() > 0) if self._windowed else (logodds != _UNKNOWN)
        return known, known & (logodds > self._l_occ)

    # -- queries ---------------------------------------------------------------------------------
    def _sync(self) -> None:
        """Nothing derived to catch up: the grid is updated at integration, the clearance field
        refreshes itself per query."""

    def _obstacle_region(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray:
        known, occupied = self._states(self._store.region("logodds", lo, shape),
                                       lambda: self._store.region("count", lo, shape))
        if self.unknown_policy == "occupied":
            occupied |= ~known
        occupied &= self._band_mask(int(lo[2]), int(shape[2]))[None, None, :]
        return occupied

    def _known_cells(self, cells: np.ndarray) -> np.ndarray:
        return self._states(self._store.get("logodds", cells), lambda: self._store.get("count", cells))[0]

    def _occupied_cells(self) -> np.ndarray:
        coords = self._store.block_coords()
        if not len(coords):
            return np.zeros((0, 3), dtype=np.int64)
        slots = self._store.slots_of_blocks(coords)
        mask = self._states(self._store.pool["logodds"][slots], lambda: self._store.pool["count"][slots])[1]
        b, x, y, z = np.nonzero(mask)
        cells = coords[b] * _BLOCK + np.stack([x, y, z], axis=1)
        return cells[self._in_band(cells)]

    def probability(self, points_world_m: np.ndarray) -> np.ndarray:
        """Occupancy probability at world points (0.5 where unknown)."""
        cells = cells_of_points(np.asarray(points_world_m, dtype=np.float64).reshape(-1, 3), self.voxel_size_m)
        raw = self._store.get("logodds", cells)
        known = self._states(raw, lambda: self._store.get("count", cells))[0]
        l = np.where(known, np.clip(raw, self._l_min, self._l_max), 0) / _SCALE
        return 1.0 / (1.0 + np.exp(-l))

    # -- building maps directly -------------------------------------------------------------------
    @classmethod
    def from_occupied_points(cls, occupied_world_m: np.ndarray, params: Optional[OccupancyParams] = None,
                             context: Optional[Context] = None, known_box=None) -> "OccupancyMap":
        """A map whose occupied cells are the cells of ``occupied_world_m`` (no frames needed).

        For planner tests and benchmarks: ``known_box=(lo_xyz, hi_xyz)`` also marks every cell of
        that box as observed (free unless occupied), for ``unknown: occupied``. Building 1e6
        occupied cells takes seconds (the clearance field is computed on the first query).
        """
        m = cls(params, context)
        occupied = np.unique(cells_of_points(np.asarray(occupied_world_m, dtype=np.float64).reshape(-1, 3), m.voxel_size_m), axis=0)
        store = m._store
        if known_box is not None:
            lo = np.floor(np.asarray(known_box[0], dtype=np.float64) / m.voxel_size_m + 0.5).astype(np.int64)
            hi = np.floor(np.asarray(known_box[1], dtype=np.float64) / m.voxel_size_m + 0.5).astype(np.int64)
            axes = [np.arange(a, b + 1) for a, b in zip(lo, hi)]
            box = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            slots, local = store.locate(box, create=True, stamp=0)
            store.pool["logodds"][slots, local[:, 0], local[:, 1], local[:, 2]] = m._l_min
            if m._windowed:
                store.pool["count"][slots, local[:, 0], local[:, 1], local[:, 2]] = 1
            if m.unknown_policy == "occupied":
                m._field.mark_dirty(box[m._in_band(box)])
        slots, local = store.locate(occupied, create=True, stamp=0)
        store.pool["logodds"][slots, local[:, 0], local[:, 1], local[:, 2]] = m._l_max
        if m._windowed:
            store.pool["count"][slots, local[:, 0], local[:, 1], local[:, 2]] = 1
        m._field.mark_dirty(occupied[m._in_band(occupied)])
        if len(store) > m.params.max_blocks:
            raise MapFullError(f"from_occupied_points: {len(store)} blocks exceed max_blocks {m.params.max_blocks}")
        return m

    # -- files -----------------------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        path = Path(path)
        self._sync()
        arrays = {"format": np.array(_FORMAT), "params": np.array(self.params.model_dump_json()),
                  "frames_integrated": np.array(self._frames_integrated)}
        arrays.update(self._store.to_arrays("cells_"))
        arrays.update(self._field.to_arrays("distance_"))
        arrays["window_index"] = np.array([w[0] for w in self._window], dtype=np.int64)
        for i, (_, hits, free) in enumerate(self._window):
            arrays[f"window_hits_{i}"] = hits
            arrays[f"window_free_{i}"] = free
        if self._recent is not None:
            arrays.update(self._recent.to_arrays("recent_"))
        save_npz(path, arrays)
        return path

    @classmethod
    def load(cls, path: Path, context: Optional[Context] = None) -> "OccupancyMap":
        path = Path(path)
        data = load_npz(path, "an occupancy map")
        fmt = str(data["format"])
        if fmt not in (_FORMAT, _FORMAT_V1):
            raise ValueError(f"{path}: format {fmt!r}, expected {_FORMAT!r}")
        params = cls.Params(**json.loads(str(data["params"])))
        m = cls(params, context)
        m._frames_integrated = int(data["frames_integrated"])
        if fmt == _FORMAT_V1 and not m._windowed:  # v1 kept a count: unobserved cells become _UNKNOWN
            data = dict(data)
            data["cells_logodds"] = np.where(np.asarray(data["cells_count"]) > 0, data["cells_logodds"], _UNKNOWN).astype(np.int16)
        m._store.load_arrays(data, "cells_")
        m._field.load_arrays(data, "distance_")
        for i, index in enumerate(data["window_index"].tolist()):
            m._window.append((int(index), data[f"window_hits_{i}"], data[f"window_free_{i}"]))
        if m._recent is not None:
            m._recent.load_arrays(data, "recent_")
        return m

    def export_ply(self, folder: Path, stem: str = "map") -> list[Path]:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        points = self.occupied_points()
        colors = height_colors(points[:, 2], self.params.obstacle_min_z_m, self.params.obstacle_max_z_m)
        return [
            write_ply_points(folder / f"{stem}_occupied.ply", points, colors),
            write_cubes_ply(folder / f"{stem}_cubes.ply", points, self.voxel_size_m, colors),
        ]

    def known_cell_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(cells (N, 3) int64, occupied (N,) bool) of every observed cell, whatever its height
        (the obstacle band is the planner's view; a file of the map keeps everything)."""
        coords = self._store.block_coords()
        if not len(coords):
            return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=bool)
        slots = self._store.slots_of_blocks(coords)
        known, occupied = self._states(self._store.pool["logodds"][slots], lambda: self._store.pool["count"][slots])
        b, x, y, z = np.nonzero(known)
        return coords[b] * _BLOCK + np.stack([x, y, z], axis=1), occupied[b, x, y, z]

    def export_formats(self, folder: Path, stem: str = "map") -> list[Path]:
        """OctoMap's ``.bt`` beside the PLY (octovis and ROS tools read it)."""
        return [self.export_bt(Path(folder) / f"{stem}.bt")]

    def export_bt(self, path: Path) -> Path:
        """The map in OctoMap's binary tree format (octovis, ROS); see ``octomap_bt`` for the
        half-voxel offset between the two grids."""
        cells, occupied = self.known_cell_states()
        return write_bt(path, cells, occupied, self.voxel_size_m)

    def stats(self) -> dict:
        self._sync_all()
        window_bytes = sum(h.nbytes + f.nbytes for _, h, f in self._window)
        out = {
            "backend": "occupancy",
            "occupied_cells": int(len(self._occupied_cells())),
            "known_cells": int(len(self.known_cell_states()[0])),
            "blocks": len(self._store),
            "max_blocks": self.params.max_blocks,
            "evicted_blocks": int(self._evicted_blocks),
            "bytes": int(self._store.nbytes + self._field.nbytes + window_bytes),
        }
        out.update(self._common_stats())
        return out
