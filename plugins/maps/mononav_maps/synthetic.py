"""Synthetic obstacle sets for benchmarks and planner tests.

``hallway_points(n)`` gives about ``n`` occupied cell centres shaped like a fused TSDF hallway:
two walls 2.5 m apart along +x, each a slab 8 voxels thick (a TSDF marks the truncation band
behind a surface) and as tall as the default obstacle band (0.10-2.20 m), long enough to hold
``n`` cells. Build a map from it with::

    from mononav_maps.occupancy import OccupancyMap
    from mononav_maps.synthetic import hallway_points
    params = OccupancyMap.Params(voxel_size_m=3 / 64)
    m = OccupancyMap.from_occupied_points(hallway_points(100_000, 3 / 64), params)
"""

from __future__ import annotations

import math

import numpy as np


def hallway_points(n_occupied: int, voxel_size_m: float = 3.0 / 64.0, width_m: float = 2.5,
                   thickness_voxels: int = 8, z_range_m=(0.10, 2.20)) -> np.ndarray:
    """(n_occupied, 3) cell centres of two parallel wall slabs starting at x = 0 (see module doc)."""
    v = float(voxel_size_m)
    z_cells = np.arange(math.ceil(z_range_m[0] / v), math.floor(z_range_m[1] / v) + 1)
    half = int(round(width_m / 2 / v))
    thick = np.arange(thickness_voxels)
    y_cells = np.concatenate([half + thick, -half - thick])
    per_x = len(z_cells) * len(y_cells)
    n_x = int(math.ceil(n_occupied / per_x))
    x, y, z = np.meshgrid(np.arange(n_x), y_cells, z_cells, indexing="ij")
    cells = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)[: int(n_occupied)]
    return cells.astype(np.float64) * v


def hallway_length_m(n_occupied: int, voxel_size_m: float = 3.0 / 64.0) -> float:
    """Length of the hallway :func:`hallway_points` builds for ``n_occupied`` cells."""
    pts = hallway_points(n_occupied, voxel_size_m)
    return float(pts[:, 0].max())
