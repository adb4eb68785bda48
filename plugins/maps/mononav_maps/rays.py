"""Depth pixels to world rays: end points (hits) and the cells the rays pass through."""

from __future__ import annotations

import numpy as np

from .blockstore import cells_of_points, pack, unpack
from .inputs import CheckedFrame


def subsampled_rays(frame: CheckedFrame, stride_px: int):
    """World origin (3,), unit directions (R, 3) and ranges (R,) of every ``stride_px``-th valid pixel."""
    s = int(stride_px)
    off = s // 2
    depth = frame.depth_m[off::s, off::s]
    rays_camera = frame.camera.ray_directions()[off::s, off::s]
    valid = depth > 0
    rays_camera = rays_camera[valid]
    range_m = depth[valid].astype(np.float64) / rays_camera[:, 2]  # z-depth -> distance along the ray
    R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    return t.copy(), rays_camera @ R.T, range_m


def hit_and_free_cells(frame: CheckedFrame, stride_px: int, voxel_size_m: float):
    """Packed keys of the cells hit by the rays and of the cells they cross before the hit.

    Free samples are one voxel apart and stop one voxel short of the hit, so a surface never
    carves itself; a cell both hit and crossed in one frame counts as hit (OctoMap's rule).
    """
    origin, dirs, range_m = subsampled_rays(frame, stride_px)
    if len(range_m) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    hits = np.unique(pack(cells_of_points(origin + dirs * range_m[:, None], voxel_size_m)))
    n_free = np.maximum(np.floor((range_m - voxel_size_m) / voxel_size_m).astype(np.int64), 0)
    total = int(n_free.sum())
    if total == 0:
        return hits, np.zeros(0, dtype=np.int64)
    ray = np.repeat(np.arange(len(n_free)), n_free)
    starts = np.repeat(np.cumsum(n_free) - n_free, n_free)
    t = (np.arange(total) - starts + 0.5) * voxel_size_m
    samples = origin + dirs[ray] * t[:, None]
    free = np.unique(pack(cells_of_points(samples, voxel_size_m)))
    free = free[~np.isin(free, hits, assume_unique=True)]
    return hits, free


def keys_to_cells(keys: np.ndarray) -> np.ndarray:
    return unpack(keys)
