"""The obstacles seen over the last metres of flight, placed with their own (recent) poses.

Why: a map fused in the odometry frame drifts, and a monocular network's error is worst near. In
the simulator's dead end (odometry scale error per run, the ZoeDepth-like error model of
``oracle.py``), the head-on wall is seen well from ~2 m (the model's near knee), then, as the
vehicle closes in, each frame sees it 2-3x too far (0.5 m read as 1.2 m, as ZoeD_N over-estimates
close walls), and those frames carve the fused wall away and rebuild it farther; add 0.5 m of
odometry drift since the early frames and the map's wall ends up a metre beyond the real one
relative to the vehicle. Planners ask ``clearance`` of the map; a map with this layer answers the
distance to the nearer of its fused obstacles and every obstacle cell that at least
``min_frames`` frames taken while the vehicle flew its last ``path_m`` metres saw (later frames
never carve it). A point kept this way is off by at most the odometry drift over ``path_m`` of
flight plus its frame's own depth error, whatever the map's history, so a head-on wall that was
once seen at a reliable range stays where it was seen. A union also keeps every frame's worst
depth error: over the whole image that cost a third of the standard suite's goals, so
``configs/default.yaml`` keeps only a 20-degree cone around the optical axis, from 0.25 m up
(docs/maps.md, "Recent obstacles"); the plugin's own default is off.

The layer's cells join the fused map's obstacle cells in the map's clearance field (the map's
``_obstacle_region`` ORs them in, and every cell that enters or leaves the union marks its field
blocks dirty), so a clearance query costs what it cost before, stays the field's lower bound of
the distance to the obstacle cell centres, and ``occupied_points`` (what RRT*'s swept check and
the route read) includes them. Obstacles are the cells (``cells_of_points`` of each valid pixel's
end point within ``range_m``) inside the height band. The window is measured along the frames' camera positions (the map knows no
other path), so frames taken while yawing in place stay; ``max_frames`` bounds the memory.
"""

from __future__ import annotations

from collections import deque
from typing import Optional
import numpy as np
from .blockstore import cells_of_points, unique_keys, unpack
from .inputs import CheckedFrame


class RecentObstacles:
    """Per remembered frame: its camera position and its obstacle cells (packed int64 keys); the
    layer is the cells that at least ``min_frames`` of the remembered frames saw."""

    def __init__(self, path_m: float, max_frames: int, voxel_size_m: float, band_cells: tuple[int, int],
                 range_m: float, min_frames: int = 2, stride_px: int = 3, cone_deg: Optional[float] = None):
        self.path_m = float(path_m)
        # Only rays within cone_deg / 2 of the optical axis (None: the whole image): the head-on
        # obstacle is what drift and the near-field error hide; oblique pixels add side-wall phantoms.
        self.min_axis_cos = -1.0 if cone_deg is None else float(np.cos(np.radians(cone_deg) / 2))
        self.max_frames = int(max_frames)
        self.min_frames = int(min_frames)
        self.voxel_size_m = float(voxel_size_m)
        self.band_cells = band_cells
        self.range_m = float(range_m)
        self.stride_px = int(stride_px)
        self._ring: deque[np.ndarray] = deque()
        self._positions: deque[np.ndarray] = deque()
        self._steps_m: deque[float] = deque()  # camera displacement from the previous frame
        self._keys = np.zeros(0, np.int64)  # sorted packed keys of every cell some frame saw
        self._counts = np.zeros(0, np.int32)  # how many remembered frames saw each
        self._union = np.zeros(0, np.int64)  # sorted packed keys of the layer's cells
        self._cells = np.zeros((0, 3), np.int64)
        self._rays: dict = {}  # (camera, stride) -> subsampled unit rays; a camera is a value object

    def add(self, frame: CheckedFrame) -> np.ndarray:
        """Remember the frame's obstacle cells (end points of valid pixels within ``range_m``);
        returns the (K, 3) cells that entered or left the layer."""
        s = self.stride_px
        off = s // 2
        depth = frame.depth_m[off::s, off::s]
        key = (frame.camera, s)
        if key not in self._rays:
            if len(self._rays) >= 4:
                self._rays.clear()
            self._rays[key] = np.ascontiguousarray(frame.camera.ray_directions()[off::s, off::s])
        rays = self._rays[key]  # unit rays, camera frame
        valid = (depth > 0) & (depth <= self.range_m) & (rays[..., 2] >= self.min_axis_cos)
        z = depth[valid].astype(np.float64)
        dirs = rays[valid]
        points_camera = dirs * (z / dirs[:, 2])[:, None]  # z-depth along each ray
        R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
        cells = cells_of_points(points_camera @ R.T + t, self.voxel_size_m)
        in_band = (cells[:, 2] >= self.band_cells[0]) & (cells[:, 2] <= self.band_cells[1])
        keys, _ = unique_keys(cells[in_band])
        return self.add_keys(keys, t)

    def _count(self, keys: np.ndarray, delta: int) -> None:
        """Add ``delta`` to the frame counts of ``keys`` (distinct); cells at 0 are dropped."""
        idx = np.searchsorted(self._keys, keys)
        present = idx < len(self._keys)
        present[present] = self._keys[idx[present]] == keys[present]
        np.add.at(self._counts, idx[present], delta)
        if delta > 0 and not present.all():
            new = np.sort(keys[~present])
            self._keys = np.concatenate([self._keys, new])
            self._counts = np.concatenate([self._counts, np.full(len(new), delta, np.int32)])
            order = np.argsort(self._keys, kind="stable")
            self._keys, self._counts = self._keys[order], self._counts[order]
        if delta < 0:
            keep = self._counts > 0
            self._keys, self._counts = self._keys[keep], self._counts[keep]

    def add_keys(self, keys: np.ndarray, camera_position_m: np.ndarray) -> np.ndarray:
        position = np.asarray(camera_position_m, dtype=np.float64).reshape(3)
        keys = np.unique(np.asarray(keys, dtype=np.int64))
        step = float(np.linalg.norm(position - self._positions[-1])) if self._positions else 0.0
        self._ring.append(keys)
        self._positions.append(position)
        self._steps_m.append(step)
        self._count(keys, +1)
        # Forget the oldest frames once the path flown since them exceeds path_m (the newest
        # frame always stays), or beyond max_frames.
        flown_since_oldest = sum(list(self._steps_m)[1:])
        while len(self._ring) > 1 and (len(self._ring) > self.max_frames or flown_since_oldest > self.path_m):
            self._count(self._ring.popleft(), -1)
            self._positions.popleft()
            self._steps_m.popleft()
            flown_since_oldest -= self._steps_m[0]
        # A cell joins once min_frames frames saw it (counts are numbers of frames: each frame's
        # keys are distinct). That removes one-off errors (a noisy pixel, a wall each closer
        # frame reads farther), not a persistent scale error read short: such a point moves at
        # only (1 - s) of the vehicle's speed and lands in the same cell again (docs/maps.md).
        union = self._keys[self._counts >= self.min_frames]
        changed = np.setxor1d(self._union, union, assume_unique=True)
        self._union, self._cells = union, (unpack(union) if len(union) else np.zeros((0, 3), np.int64))
        return unpack(changed) if len(changed) else np.zeros((0, 3), np.int64)

    @property
    def keys_per_frame(self) -> list[np.ndarray]:
        return list(self._ring)

    def cells(self) -> np.ndarray:
        """(M, 3) int64 distinct cells seen as obstacles by the remembered frames."""
        return self._cells

    def keys(self) -> np.ndarray:
        """Sorted packed keys of :meth:`cells`."""
        return self._union

    def region(self, lo: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """Dense bool (x, y, z) array over cells [lo, lo + shape): True at a remembered cell."""
        out = np.zeros(tuple(int(n) for n in shape), dtype=bool)
        c = self._cells
        if len(c):
            rel = c - np.asarray(lo, dtype=np.int64)
            inside = np.all((rel >= 0) & (rel < np.asarray(shape, dtype=np.int64)), axis=1)
            r = rel[inside]
            out[r[:, 0], r[:, 1], r[:, 2]] = True
        return out

    @property
    def nbytes(self) -> int:
        return int(sum(k.nbytes for k in self._ring))

    def to_arrays(self, prefix: str) -> dict:
        out = {f"{prefix}count": np.array(len(self._ring)),
               f"{prefix}positions": np.array(list(self._positions), dtype=np.float64).reshape(-1, 3)}
        for i, keys in enumerate(self._ring):
            out[f"{prefix}{i}"] = keys
        return out

    def load_arrays(self, data, prefix: str) -> None:
        """Restore the frames; the field saved beside them already accounts for their cells."""
        if f"{prefix}count" not in data:
            return
        positions = data[f"{prefix}positions"]
        for i in range(int(data[f"{prefix}count"])):
            self.add_keys(data[f"{prefix}{i}"], positions[i])


__all__ = ["RecentObstacles"]
