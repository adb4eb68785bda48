"""What the two voxel maps share: parameters, the height band, and the planner queries.

Both maps keep their cells on the grid ``cell * voxel_size_m`` (cell centres) and tell a
:class:`~mononav_maps.clearance.ClearanceField` which cells' obstacle state changed. Integrating a
frame stays cheap: derived state is brought up to date lazily (``_sync``) before a query, and the
field only recomputes the out-of-date blocks that a query actually reads.
"""

from __future__ import annotations

import abc
import math
from typing import Generic, Literal, Optional, TypeVar

import numpy as np
from pydantic import Field, model_validator

from mononav_core.interfaces import Context, MapBackend, Params

from .blockstore import cells_of_points, pack, unpack
from .clearance import ChangeLog, ClearanceField
from .inputs import CheckedFrame, check_points
from .recent_obstacles import RecentObstacles


class VoxelMapParams(Params):
    """Parameters common to the voxel maps (the obstacle height band is in world z, floor at 0).

    The default band 0.10-2.20 m leaves out the floor (z = 0) and the 2.5-3 m ceilings of the
    simulated hallways, as the original MonoNav's height filter did.
    """

    voxel_size_m: float = Field(0.05, ge=0.01, le=1.0, description="edge of a cell (m); >= 1 cm bounds the memory a map can take")
    max_clearance_m: float = Field(1.0, gt=0.0, le=5.0, description="distances above this are reported as this")
    unknown: Literal["free", "occupied"] = Field("free", description="how unseen space counts in clearance")
    obstacle_min_z_m: float = Field(0.10, description="cells below this height are never obstacles (floor)")
    obstacle_max_z_m: float = Field(2.20, description="cells above this height are never obstacles (ceiling)")
    depth_max_m: float = Field(7.0, gt=0.0, description="depth beyond this is dropped")
    window_frames: Optional[int] = Field(None, ge=1, description="only the last N frames count (None: all)")
    recent_obstacles_path_m: float = Field(
        0.0, ge=0.0, le=20.0,
        description="also keep clear of every obstacle point seen while the vehicle flew its last N metres, "
                    "never carved by later frames (0: off; docs/maps.md, 'Recent obstacles')")
    recent_obstacles_max_frames: int = Field(
        128, ge=1, le=512, description="at most this many frames in the recent layer (memory; 32 s at 4 Hz: a yaw scan in place keeps what it saw before)")
    recent_obstacles_min_frames: int = Field(
        2, ge=1, le=16, description="a cell joins the recent layer once this many of its frames saw it (one frame's depth error does not repeat in place)")
    recent_obstacles_range_m: float = Field(3.0, gt=0.0, description="depth beyond this is left out of the recent layer")
    recent_obstacles_cone_deg: Optional[float] = Field(
        None, gt=0.0, le=180.0, description="only pixels within this cone around the optical axis join the recent layer (null: all)")
    recent_obstacles_min_z_m: Optional[float] = Field(
        None, description="the recent layer's obstacles start at this height (null: obstacle_min_z_m)")

    @model_validator(mode="after")
    def _check(self):
        if not self.obstacle_min_z_m < self.obstacle_max_z_m:
            raise ValueError(
                f"obstacle_min_z_m ({self.obstacle_min_z_m}) must be below obstacle_max_z_m ({self.obstacle_max_z_m})"
            )
        if self.max_clearance_m < self.voxel_size_m:
            raise ValueError(f"max_clearance_m ({self.max_clearance_m}) must be at least voxel_size_m ({self.voxel_size_m})")
        return self


VP = TypeVar("VP", bound=VoxelMapParams)  # a voxel map's params: VoxelMapParams or a subclass


class VoxelMap(MapBackend[VP], Generic[VP]):
    """Base of the voxel maps: queries through the incremental clearance field."""

    Params = VoxelMapParams

    def __init__(self, params: Optional[VP] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        v = p.voxel_size_m
        self._band_cells = (int(math.ceil(p.obstacle_min_z_m / v - 1e-9)), int(math.floor(p.obstacle_max_z_m / v + 1e-9)))
        self._field = ClearanceField(v, p.max_clearance_m, self._band_cells, self._field_obstacles)
        self._frames_integrated = 0
        recent_band = self._band_cells if p.recent_obstacles_min_z_m is None else (
            max(self._band_cells[0], int(math.ceil(p.recent_obstacles_min_z_m / v - 1e-9))), self._band_cells[1])
        self._recent = (RecentObstacles(p.recent_obstacles_path_m, p.recent_obstacles_max_frames, v, recent_band,
                                        min(p.recent_obstacles_range_m, p.depth_max_m), p.recent_obstacles_min_frames,
                                        cone_deg=p.recent_obstacles_cone_deg)
                        if p.recent_obstacles_path_m > 0 else None)

    # -- MapBackend properties ----------------------------------------------------------------
    @property
    def max_clearance_m(self) -> float:
        return float(self.params.max_clearance_m)

    @property
    def unknown_policy(self) -> str:
        return self.params.unknown

    @property
    def voxel_size_m(self) -> float:
        return float(self.params.voxel_size_m)

    @property
    def known_cell_m(self) -> float:
        """``known`` is constant on each cell (it is decided from the cell of the point), so a
        planner may ask once per cell and remember the answer."""
        return float(self.params.voxel_size_m)

    # -- what subclasses provide --------------------------------------------------------------
    @abc.abstractmethod
    def _sync(self) -> None:
        """Bring the derived state (occupancy, clearance field) up to date with the frames."""

    @abc.abstractmethod
    def _obstacle_region(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """Dense bool (x, y, z) array over cells [lo, lo + shape): True where a cell is an obstacle."""

    @abc.abstractmethod
    def _known_cells(self, cells: np.ndarray) -> np.ndarray:
        """(N, 3) cells -> (N,) bool observed."""

    @abc.abstractmethod
    def _occupied_cells(self) -> np.ndarray:
        """(M, 3) int64 occupied cells (inside the band)."""

    # -- helpers --------------------------------------------------------------------------------
    def _band_mask(self, lo_z: int, n_z: int) -> np.ndarray:
        z = np.arange(lo_z, lo_z + n_z)
        return (z >= self._band_cells[0]) & (z <= self._band_cells[1])

    def _in_band(self, cells: np.ndarray) -> np.ndarray:
        return (cells[:, 2] >= self._band_cells[0]) & (cells[:, 2] <= self._band_cells[1])

    def _remember_recent(self, frame: CheckedFrame) -> None:
        """Subclasses call this once a frame is integrated (see recent_obstacles.py)."""
        if self._recent is not None:
            self._field.mark_dirty(self._recent.add(frame))

    def _field_obstacles(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """What the clearance field keeps clear of: the fused obstacles, and the recent layer's."""
        region = self._obstacle_region(lo, shape)
        if self._recent is not None:
            region |= self._recent.region(lo, shape)
        return region

    # -- queries ----------------------------------------------------------------------------------
    def clearance(self, points_world_m: np.ndarray) -> np.ndarray:
        p = check_points(points_world_m, "clearance")
        self._sync()
        d = self._field.distance(p)
        if self.unknown_policy == "occupied":
            d[~self._known_cells(cells_of_points(p, self.voxel_size_m))] = 0.0
        return d

    def known(self, points_world_m: np.ndarray) -> np.ndarray:
        p = check_points(points_world_m, "known")
        self._sync()
        return self._known_cells(cells_of_points(p, self.voxel_size_m))

    def occupied_points(self) -> np.ndarray:
        self._sync()
        cells = self._occupied_cells()
        if self._recent is not None and len(self._recent.keys()):
            cells = unpack(np.union1d(pack(cells), self._recent.keys()))
        return cells.astype(np.float64) * self.voxel_size_m

    # -- for caches kept beside the map (the horizon route's planar obstacles) ----------------------
    @property
    def band_cells(self) -> tuple[int, int]:
        """Inclusive range of cell z indices that can hold obstacles (``occupied_points`` lie in it)."""
        return self._band_cells

    def watch_occupied(self) -> ChangeLog:
        """A log of the clearance field's blocks (``log.block_size`` cells per side) whose occupied
        cells may change from now on; read it with :meth:`occupied_changes`."""
        return self._field.watch()

    def occupied_changes(self, log: ChangeLog) -> tuple[np.ndarray, bool]:
        """Bring the map up to date, then ``log.take()``: (packed keys of changed blocks, reset)."""
        self._sync()
        return log.take()

    def occupied_region(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """Dense bool (x, y, z) over cells [lo, lo + shape): True at the cells of
        :meth:`occupied_points` (fused obstacles and the recent layer's; unobserved cells are not
        occupied here, whatever the unknown policy)."""
        self._sync()
        lo = np.asarray(lo, dtype=np.int64)
        shape = np.asarray(shape, dtype=np.int64)
        region = self._obstacle_region(lo, shape)
        if self.unknown_policy == "occupied" and region.any():  # the region counts unobserved cells too
            axes = [np.arange(a, a + n) for a, n in zip(lo, shape)]
            cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            region &= self._known_cells(cells).reshape(region.shape)
        if self._recent is not None:
            region |= self._recent.region(lo, shape)
        return region

    def _sync_all(self) -> None:
        """Bring everything up to date, the whole clearance field included (for figures that
        must not depend on which queries came before)."""
        self._sync()
        self._field.refresh_all()

    def _common_stats(self) -> dict:
        return {
            "frames_integrated": int(self._frames_integrated),
            "window_frames": self.params.window_frames,
            "recent_obstacle_cells": int(len(self._recent.cells())) if self._recent is not None else 0,
            "clearance_blocks": len(self._field.store),
            "clearance_bytes": int(self._field.nbytes),
            "voxel_size_m": self.voxel_size_m,
            "max_clearance_m": self.max_clearance_m,
            "unknown": self.unknown_policy,
        }
