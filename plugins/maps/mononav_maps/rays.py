"""Depth pixels to the cells a frame hits and the cells its rays cross before the hit.

The rule (what the occupancy map says): a ray through a valid pixel hits the cell of its end
point; it crosses the cells of its samples at ``t = (k + 1/2) v`` for ``k < floor((r - v) / v)``
(one voxel apart, the last at least 1.5 voxels short of the hit, so a surface never carves
itself); a cell
both hit and crossed in one frame counts as hit (OctoMap's rule); each cell is updated once per
frame however many rays reach it (OctoMap's ``discretize`` idea, done here on the cells).

How it is computed cheaply:

* De-duplication on a dense byte grid over the frame's bounding box (no sort): each sample
  writes 1, each hit 2, and one ``flatnonzero`` lists the distinct cells. Boxes too large for
  that (very small voxels, long ranges) fall back to sorting packed keys.
* Coarse carving (``coarse=True``): where the rays are denser than the cells, neighbouring rays
  cross the same cells, so a tile of 2^j x 2^j rays carves, with ONE of its rays, the stretch of
  the range over which neighbouring tiles' rays are at most ``spacing_voxels`` (1/2) voxels
  apart, and only up to the shortest free stretch of the tile's rays; finer tiles (and at last
  every ray) carve the rest, and the rays on the image's edge carve their whole length. Every carved sample
  is therefore a sample of the exact rule (it lies on a real ray, short of that ray's own hit):
  the free cells are a subset of the exact rule's, never more, so a surface is never cleared
  that the exact rule would keep. What can be missed are cells only the skipped rays reached,
  at the image edges and tile boundaries (measured in bench/bench_occupancy_peer.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .blockstore import pack, unpack
from .inputs import CheckedFrame

_DENSE_MAX_CELLS = 1 << 26  # 64 MiB of bytes: beyond this the frame's box is sorted instead
_CHUNK_SAMPLES = 1 << 21  # samples generated at once (bounds the temporaries to ~50 MB)
_PAD = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Rays:
    """Rays of one frame on the (subsampled) pixel grid: origin and directions in cell units.

    ``origin_c`` is ``t / v + 1/2`` (so ``floor(origin_c + d * s)`` is the cell of the point at
    ``s`` voxels along unit direction ``d``), ``dirs`` (h, w, 3) world unit directions,
    ``n_free`` (h, w) the number of free samples of each ray (0 where the pixel is invalid),
    ``hits`` (M, 3) the cells of the valid rays' end points.
    """

    origin_c: np.ndarray
    dirs: np.ndarray
    n_free: np.ndarray
    hits: np.ndarray
    spacing_rad: float


def frame_rays(frame: CheckedFrame, stride_px: int, voxel_size_m: float, ray_cache: dict | None = None) -> Rays:
    """``ray_cache``: a dict the caller keeps, holding each camera's subsampled unit rays (the
    validated frame's camera is a new object each time, so its own cache does not last)."""
    s = int(stride_px)
    off = s // 2
    depth = frame.depth_m[off::s, off::s]
    key = (frame.camera, s)
    rays_camera = None if ray_cache is None else ray_cache.get(key)
    if rays_camera is None:
        rays_camera = np.ascontiguousarray(frame.camera.ray_directions()[off::s, off::s])
        if ray_cache is not None:
            if len(ray_cache) >= 4:
                ray_cache.clear()
            ray_cache[key] = rays_camera
    R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    valid = depth > 0
    range_m = np.zeros(depth.shape)
    range_m[valid] = depth[valid].astype(np.float64) / rays_camera[..., 2][valid]  # z-depth -> distance along the ray
    dirs = rays_camera @ R.T
    v = float(voxel_size_m)
    # The same float expression as blockstore.cells_of_points, so hits are that function's cells.
    ends = t + dirs[valid] * range_m[valid][:, None]
    hits = np.floor(ends / v + 0.5).astype(np.int64)
    n_free = np.zeros(depth.shape, dtype=np.int64)
    n_free[valid] = np.maximum(np.floor((range_m[valid] - v) / v).astype(np.int64), 0)
    cam = frame.camera
    spacing = s / min(cam.fx, cam.fy)  # angle between neighbouring rays at the image centre (largest)
    return Rays(t / v + 0.5, dirs, n_free, hits, spacing)


def _pool_min(a: np.ndarray) -> np.ndarray:
    """2x2 min pooling, odd edges padded so they do not lower the minimum."""
    h, w = a.shape
    if h % 2 or w % 2:
        p = np.full((h + h % 2, w + w % 2), _PAD, dtype=a.dtype)
        p[:h, :w] = a
        a = p
    return np.minimum(np.minimum(a[0::2, 0::2], a[0::2, 1::2]), np.minimum(a[1::2, 0::2], a[1::2, 1::2]))


def _pool_rep(rep: np.ndarray) -> np.ndarray:
    """Representative ray of each 2x2 group: the lower-right child if it exists (the tile's
    centre), otherwise the upper-left one (always there)."""
    h, w = rep.shape
    p = np.full((h + h % 2, w + w % 2), -1, dtype=rep.dtype)
    p[:h, :w] = rep
    out = p[1::2, 1::2].copy()
    missing = out < 0
    out[missing] = p[0::2, 0::2][missing]
    return out


def free_segments(rays: Rays, voxel_size_m: float, coarse: bool, spacing_voxels: float = 0.5, border: bool = True):
    """(ray index into the flattened grid, first sample, end sample) of every stretch to carve."""
    n0 = rays.n_free
    h, w = n0.shape
    flat_index = np.arange(h * w, dtype=np.int64).reshape(h, w)
    if not coarse:
        keep = n0.ravel() > 0
        return flat_index.ravel()[keep], np.zeros(int(keep.sum()), np.int64), n0.ravel()[keep]
    # Level j tiles (2^j rays a side) are spaced 2^j * spacing_rad apart: close enough for the
    # samples before T_j = spacing_voxels * v / (2^j * spacing_rad), i.e. k < E_j.
    levels_n, levels_rep, ends = [n0], [flat_index], [None]
    j = 1
    while min(levels_n[-1].shape) > 1:
        T_j = spacing_voxels * voxel_size_m / ((1 << j) * rays.spacing_rad)
        E_j = int(math.ceil(T_j / voxel_size_m - 0.5))
        if E_j < 1:
            break
        levels_n.append(_pool_min(levels_n[-1]))
        levels_rep.append(_pool_rep(levels_rep[-1]))
        ends.append(E_j)
        j += 1
    rep_out, k0_out, k1_out = [], [], []
    start = np.zeros((1, 1), dtype=np.int64)
    for level in range(len(levels_n) - 1, -1, -1):
        n = levels_n[level]
        hh, ww = n.shape
        start = np.repeat(np.repeat(start, 2, axis=0), 2, axis=1)[:hh, :ww] if level < len(levels_n) - 1 else np.zeros((hh, ww), np.int64)
        end = n if level == 0 else np.minimum(n, ends[level])
        end = np.maximum(end, start)
        carve = end > start
        rep_out.append(levels_rep[level][carve])
        k0_out.append(start[carve])
        k1_out.append(end[carve])
        start = end
    if border:
        # The tiles' rays stop half a tile short of the image edge: the edge rays carve their whole length.
        edge = np.zeros((h, w), bool)
        edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
        edge &= n0 > 0
        rep_out.append(flat_index[edge]); k0_out.append(np.zeros(int(edge.sum()), np.int64)); k1_out.append(n0[edge])
    return np.concatenate(rep_out), np.concatenate(k0_out), np.concatenate(k1_out)


class _CellSet:
    """Distinct cells of a frame: a byte grid over its box, or sorted packed keys."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        self.lo = lo - 1  # a margin, so that every coordinate minus lo is >= 1 and truncation is floor
        self.shape = (hi - self.lo + 2).astype(np.int64)
        self.dense = int(np.prod(self.shape)) <= _DENSE_MAX_CELLS
        if self.dense:
            self.grid = np.zeros(int(np.prod(self.shape)), dtype=np.uint8)
        else:
            self.keys = {1: [], 2: []}

    def add(self, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, code: int) -> None:
        """Cells ``floor(f)`` of float coordinates already shifted by ``-lo`` (all >= 1)."""
        x, y, z = fx.astype(np.int64), fy.astype(np.int64), fz.astype(np.int64)
        if self.dense:
            ny, nz = int(self.shape[1]), int(self.shape[2])
            self.grid[(x * ny + y) * nz + z] = code
        else:
            self.keys[code].append(np.unique(pack(np.stack([x, y, z], axis=1) + self.lo)))

    def add_cells(self, cells: np.ndarray, code: int) -> None:
        c = (cells - self.lo).astype(np.float64)
        self.add(c[:, 0], c[:, 1], c[:, 2], code)

    def result(self):
        """(hits, free): sorted distinct (N, 3) int64 cells; a cell hit and crossed is a hit."""
        if self.dense:
            idx = np.flatnonzero(self.grid)
            code = self.grid[idx]
            ny, nz = int(self.shape[1]), int(self.shape[2])
            x, rest = np.divmod(idx, ny * nz)
            y, z = np.divmod(rest, nz)
            cells = np.stack([x, y, z], axis=1) + self.lo
            return cells[code == 2], cells[code == 1]
        hits = np.unique(np.concatenate(self.keys[2])) if self.keys[2] else np.zeros(0, np.int64)
        free = np.unique(np.concatenate(self.keys[1])) if self.keys[1] else np.zeros(0, np.int64)
        free = free[~np.isin(free, hits, assume_unique=True)]
        return unpack(hits), unpack(free)


def hit_and_free_cells(frame: CheckedFrame, stride_px: int, voxel_size_m: float, coarse: bool = True,
                       spacing_voxels: float = 0.5, border: bool = True, ray_cache: dict | None = None):
    """(hits (N, 3), free (M, 3)): the distinct cells a frame hits and crosses (see the module doc)."""
    rays = frame_rays(frame, stride_px, voxel_size_m, ray_cache)
    empty = np.zeros((0, 3), dtype=np.int64)
    if len(rays.hits) == 0:
        return empty, empty
    rep, k0, k1 = free_segments(rays, voxel_size_m, coarse, spacing_voxels, border)
    o = rays.origin_c
    lo = np.minimum(rays.hits.min(axis=0), np.floor(o).astype(np.int64))
    hi = np.maximum(rays.hits.max(axis=0), np.floor(o).astype(np.int64))
    cells = _CellSet(lo, hi)
    if len(rep):
        dirs = rays.dirs.reshape(-1, 3)[rep]
        base = o - cells.lo  # shift first: every coordinate is then >= 1
        counts = k1 - k0
        bounds = np.cumsum(counts)
        # Chunks of whole segments of at most ~_CHUNK_SAMPLES samples each.
        cut = np.searchsorted(bounds, np.arange(_CHUNK_SAMPLES, int(bounds[-1]), _CHUNK_SAMPLES), side="left")
        edges = np.unique(np.concatenate([[0], cut + 1, [len(counts)]]).clip(0, len(counts)))
        for a, b in zip(edges[:-1], edges[1:]):
            c = counts[a:b]
            total = int(c.sum())
            if total == 0:
                continue
            seg = np.repeat(np.arange(b - a), c)
            first = np.cumsum(c) - c
            t = np.arange(total, dtype=np.float64) - np.repeat(first - k0[a:b], c) + 0.5  # sample index k + 1/2
            d = dirs[a:b]
            cells.add(base[0] + d[seg, 0] * t, base[1] + d[seg, 1] * t, base[2] + d[seg, 2] * t, 1)
    cells.add_cells(rays.hits, 2)
    return cells.result()
