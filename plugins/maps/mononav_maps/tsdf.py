"""TSDF map on Open3D's tensor VoxelBlockGrid, with the original MonoNav's defaults and
obstacle filter.

Defaults: the original's voxel 3/64 m, truncation 8 voxels and weight threshold 3.0, depth_max
7 m; blocks of 16^3 voxels are ours (the original used ``block_resolution=1``, one voxel per
block, with ``block_count=50000``): a memory-layout choice, the integration rule is Open3D's either way. A voxel is an obstacle when tsdf < 0, weight > threshold (strictly,
as Open3D compares) and its centre lies in the height band.

``known``: a TSDF keeps only the truncation band around surfaces, so voxels with a measurement
(weight > 0) do not cover the free space in front of them. The map therefore also tracks the
observed space on a coarse grid (``seen_voxel_m``, :mod:`seen_space`): ``known`` is True in a
voxel with weight > 0 or in a seen cell. ``unknown: occupied`` is still refused (use
``occupancy``): clearance comes from the TSDF obstacles only.

Memory: Open3D allocates ``block_count`` blocks up front (reported as ``preallocated_bytes``);
on CPU its hash map would silently grow past that, so the limit is enforced here before each
integration: ``on_full: evict`` drops the least recently touched blocks (they become unknown),
``on_full: error`` raises :class:`MapFullError` with the map unchanged.

Sliding window (``window_frames: N``): the last N validated frames are kept; when a frame leaves
the window the grid is rebuilt from the retained frames at the next query (N integrations per
rebuild, once per query however many frames arrived; memory N depth+colour images).
"""

from __future__ import annotations

import errno
import json
import re
from collections import deque
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from pydantic import Field, field_validator

from mononav_core.atomic import write_with_atomic
from mononav_core.geometry import invert
from mononav_core.interfaces import Context
from mononav_core.open3d_loader import import_open3d
from mononav_core.plyio import ply_incomplete, write_ply_points

from .base import VoxelMap, VoxelMapParams
from .blockstore import BlockStore, pack, unpack
from .carving import ReadingEnvelope, contradicted_cells, free_vote
from .inputs import CheckedFrame, check_frame
from .npzfile import load_npz, save_npz
from .occupancy import MapFullError
from .seen_space import SeenSpace, beyond_range, free_depth

_FORMAT = "mononav-tsdf-v2"
_READABLE = ("mononav-tsdf-v1", _FORMAT)  # v1 files have no seen-space grid: it loads empty
_KNOWN, _OCCUPIED = np.uint8(1), np.uint8(2)


class TSDFParams(VoxelMapParams):
    voxel_size_m: float = Field(3.0 / 64.0, ge=0.01, le=1.0, description="voxel edge (m); original 3/64; >= 1 cm bounds memory")
    trunc_voxels: float = Field(8.0, gt=0.0, description="truncation distance in voxels")
    weight_threshold: float = Field(3.0, ge=0.0, description="obstacles need weight > this")
    block_resolution: int = Field(16, ge=2, le=64, description="voxels per block edge")
    block_count: int = Field(4000, ge=1, description="blocks Open3D preallocates; the memory limit")
    on_full: Literal["evict", "error"] = Field("evict", description="at block_count: drop the least recently touched blocks, or raise")
    device: str = Field("CPU:0", description="Open3D device, CPU:0 or CUDA:0")
    color: bool = Field(True, description="store colour (for the exported mesh); costs 12 bytes per voxel")
    seen_voxel_m: Optional[float] = Field(
        0.1, gt=0.0, le=1.0,
        description="cell edge of the observed-space grid that known() also reports (null: known only near surfaces)",
    )
    clear_beyond_depth_max: bool = Field(
        True, description="a finite depth beyond depth_max_m still marks its ray seen up to depth_max_m (OctoMap's maxrange rule)"
    )
    carve_contradicted: bool = Field(
        False, description="a fused obstacle cell that a new reading shows no surface can be in gets a free vote "
        "(carving.py): clears phantoms the truncation band never reaches again"
    )
    carve_sigmas: float = Field(
        3.0, gt=0.0, le=20.0, description="carving: a reading may exceed the law's by exp(carve_sigmas x log_sigma) "
        "of the depth estimator's declared error envelope (the oracle's zoedepth profile: 1.68)")
    carve_knee_m: Optional[float] = Field(None, gt=0.0, description="carving: depth below which the estimator reads too far "
                                          "(null: the estimator's declared near-field law)")
    carve_exponent: Optional[float] = Field(None, gt=0.0, le=1.0, description="carving: near-field law exponent (1: none; null: declared)")
    carve_scale_margin: Optional[float] = Field(None, ge=1.0, description="carving: a reading may exceed the law's by this "
                                                "factor (null: from carve_sigmas and the declared envelope)")
    carve_margin_m: float = Field(0.5, ge=0.0, description="carving: and by this much (odometry drift since a cell was fused)")

    @field_validator("unknown")
    @classmethod
    def _free_only(cls, v):
        if v != "free":
            raise ValueError(
                "tsdf keeps only the truncation band around surfaces and cannot tell free from unseen "
                "space; use map type 'occupancy' for unknown: occupied"
            )
        return v

    @field_validator("device")
    @classmethod
    def _device(cls, v):
        if not re.fullmatch(r"(CPU|CUDA):\d+", v):
            raise ValueError(f"device must look like 'CPU:0' or 'CUDA:0', got {v!r}")
        return v


def _write_open3d(path: Path, write) -> Path:
    """An Open3D writer through the atomic path: Open3D reports a failed write (a full disk) by
    returning False, not by raising, so a torn file would otherwise be listed as written."""
    def checked(tmp: Path) -> None:
        if not write(tmp) or not tmp.is_file() or tmp.stat().st_size == 0:
            raise OSError(errno.EIO, "Open3D could not write the file (is the disk full?)", str(path))
        torn = ply_incomplete(tmp) if tmp.suffix == ".ply" else None  # Open3D may say True after RPly failed
        if torn:
            raise OSError(errno.EIO, f"Open3D wrote a torn file ({torn}; is the disk full?)", str(path))

    return write_with_atomic(path, checked)


class TSDFMap(VoxelMap[TSDFParams]):
    """Open3D TSDF fusion; see the module docstring."""

    Params = TSDFParams

    def __init__(self, params: Optional[TSDFParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        o3d = import_open3d()
        self._o3d, self._o3c = o3d, o3d.core
        if p.device.startswith("CUDA") and not o3d.core.cuda.is_available():
            raise ValueError(f"tsdf device {p.device}: this Open3D build or machine has no CUDA; use CPU:0")
        self._device = o3d.core.Device(p.device)
        self._attrs = ("tsdf", "weight", "color") if p.color else ("tsdf", "weight")
        self._channels = {"tsdf": 1, "weight": 1, "color": 3}
        self._vbg = self._new_grid()
        res = p.block_resolution
        self._mirror = BlockStore(res, {"flags": (np.uint8, 0)})
        self._touched = np.zeros(p.block_count, dtype=np.int64)  # buffer index -> last frame index
        self._dirty: list[np.ndarray] = []  # packed block coords whose voxels changed
        self._retained: deque[tuple[CheckedFrame, np.ndarray]] = deque()  # (frame, beyond-range mask)
        self._seen = SeenSpace(p.seen_voxel_m, (p.obstacle_min_z_m, p.obstacle_max_z_m)) if p.seen_voxel_m else None
        self._rebuild_pending = False
        self._trunc = float(p.trunc_voxels)
        self._K_cache: dict = {}
        self._carved_votes = 0  # free votes cast by carving (stats)
        self._evicted_blocks = 0  # blocks dropped at block_count (stats: a long flight may lose old space)
        self._envelope = ReadingEnvelope.resolve(self.context.depth_envelope, p.carve_sigmas, p.carve_margin_m,
                                                 p.carve_knee_m, p.carve_exponent, p.carve_scale_margin)

    def _new_grid(self):
        o3c, p = self._o3c, self.params
        return self._o3d.t.geometry.VoxelBlockGrid(
            attr_names=self._attrs,
            attr_dtypes=tuple(o3c.float32 for _ in self._attrs),
            attr_channels=tuple(self._channels[a] for a in self._attrs),
            voxel_size=p.voxel_size_m,
            block_resolution=p.block_resolution,
            block_count=p.block_count,
            device=self._device,
        )

    # -- integration --------------------------------------------------------------------------------
    def integrate(self, depth, T_world_camera, color=None) -> None:
        frame = check_frame(depth, T_world_camera, color, self.params.depth_max_m)
        if self._seen is not None and self.params.clear_beyond_depth_max:
            beyond = beyond_range(depth.depth_m, self.params.depth_max_m)
        else:
            beyond = np.zeros(frame.depth_m.shape, dtype=bool)
        if self.params.window_frames is not None:
            if not self._rebuild_pending:
                self._integrate_frame(frame, self._frames_integrated + 1, beyond)  # may raise: map unchanged
            self._retained.append((frame, beyond))
            if len(self._retained) > self.params.window_frames:
                self._retained.popleft()
                self._rebuild_pending = True
        else:
            self._integrate_frame(frame, self._frames_integrated + 1, beyond)
        self._frames_integrated += 1
        self._remember_recent(frame)

    def _tensors(self, frame: CheckedFrame):
        o3c, dev = self._o3c, self._device
        cam = frame.camera
        key = (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
        if key not in self._K_cache:
            self._K_cache[key] = o3c.Tensor(cam.K, o3c.float64)
        depth = self._o3d.t.geometry.Image(o3c.Tensor(frame.depth_m)).to(dev)
        extrinsic = o3c.Tensor(invert(frame.T_world_camera), o3c.float64)  # Open3D wants world -> camera
        return depth, self._K_cache[key], extrinsic

    def _integrate_frame(self, frame: CheckedFrame, index: int, beyond: np.ndarray) -> None:
        if frame.valid.any():  # nothing measured: Open3D would refuse an image that touches no block
            self._integrate_tsdf(frame, index)
        if not self.params.carve_contradicted and self._seen is None:
            return
        free = free_depth(frame.depth_m, frame.valid, beyond, self.params.depth_max_m)
        if self.params.carve_contradicted:  # after the TSDF, which may raise MapFullError with the map unchanged
            self._carve(frame, free)
        if self._seen is not None:
            self._seen.add_frame(free, frame.camera, frame.T_world_camera)

    def _carve(self, frame: CheckedFrame, free: np.ndarray) -> None:
        """One free vote for each occupied cell this frame's readings contradict (carving.py)."""
        R, v = self.params.block_resolution, self.voxel_size_m
        reach_m = self._envelope.contradiction_range_m(float(free.max(initial=0.0)))
        if reach_m <= 0.0:
            return
        self._refresh_dirty()  # the mirror's obstacles as of this frame (not _sync: a rebuild calls this)
        eye, reach_m = frame.T_world_camera[:3, 3], reach_m + v
        lo = np.array([*np.floor((eye[:2] - reach_m) / v), self._band_cells[0]], dtype=np.int64)
        hi = np.array([*np.ceil((eye[:2] + reach_m) / v), self._band_cells[1]], dtype=np.int64)
        cells = np.argwhere(self._obstacle_region(lo, hi - lo + 1)) + lo  # only what a reading can reach
        cells = cells[contradicted_cells(cells, v, free, frame.camera.K, frame.T_world_camera, self._envelope)]
        if not len(cells):
            return
        blocks = np.floor_divide(cells, R)
        keys, which = np.unique(blocks, axis=0, return_inverse=True)
        buf, found = self._vbg.hashmap().find(self._o3c.Tensor(keys.astype(np.int32)).to(self._device))
        buf, found = buf.to(self._o3c.int64).cpu().numpy(), found.cpu().numpy().astype(bool)
        which = which.reshape(-1)
        keep = found[which]  # the mirror's cells come from Open3D's blocks: all found, but check
        slot = np.cumsum(found) - 1  # a found key's index among the found keys
        local = cells[keep] - blocks[keep] * R
        b, x, y, z = slot[which[keep]], local[:, 0], local[:, 1], local[:, 2]
        buf = buf[found]
        tsdf, weight = self._read_voxels("tsdf", buf), self._read_voxels("weight", buf)
        # Open3D lays a block out [z, y, x].
        tsdf[b, z, y, x, 0], weight[b, z, y, x, 0] = free_vote(tsdf[b, z, y, x, 0], weight[b, z, y, x, 0])
        self._write_voxels("tsdf", buf, tsdf)
        self._write_voxels("weight", buf, weight)
        self._carved_votes += int(keep.sum())
        self._dirty.append(pack(keys[found].astype(np.int64)))

    def _integrate_tsdf(self, frame: CheckedFrame, index: int) -> None:
        o3c, p, hm = self._o3c, self.params, self._vbg.hashmap()
        depth, K, extrinsic = self._tensors(frame)
        try:
            blocks = self._vbg.compute_unique_block_coordinates(depth, K, extrinsic, 1.0, p.depth_max_m, self._trunc)
        except RuntimeError as exc:
            # Open3D looks for touched blocks on a pixel grid with a stride, so a frame whose few
            # valid pixels all fall between its samples (a sparse multiview estimate) touches
            # none, and Open3D refuses the frame: for Open3D it holds nothing to integrate.
            if "No block is touched" in str(exc):
                return
            raise
        buf, found = hm.find(blocks)
        n_new = int(blocks.shape[0]) - int(found.to(o3c.int64).sum().item())
        excess = hm.size() + n_new - p.block_count
        if excess > 0:
            if p.on_full == "error" or n_new > p.block_count:
                raise MapFullError(
                    f"tsdf map full: {hm.size()} blocks + {n_new} new > block_count {p.block_count} "
                    f"(raise map block_count or set on_full: evict)"
                )
            self._evict(excess, buf[found].to(o3c.int64).cpu().numpy())
        if "color" in self._attrs:
            rgb = frame.color if frame.color is not None else np.full(frame.depth_m.shape + (3,), 128, np.uint8)
            color_img = self._o3d.t.geometry.Image(o3c.Tensor(rgb.astype(np.float32) / 255.0)).to(self._device)
            self._vbg.integrate(blocks, depth, color_img, K, K, extrinsic, 1.0, p.depth_max_m, self._trunc)
        else:
            self._vbg.integrate(blocks, depth, K, extrinsic, 1.0, p.depth_max_m, self._trunc)
        buf, _ = hm.find(blocks)
        self._touched[buf.to(o3c.int64).cpu().numpy()] = index
        self._dirty.append(pack(blocks.cpu().numpy().astype(np.int64)))

    def _evict(self, count: int, protected_buf: np.ndarray) -> None:
        o3c, hm = self._o3c, self._vbg.hashmap()
        active = hm.active_buf_indices().to(o3c.int64).cpu().numpy()
        candidates = active[~np.isin(active, protected_buf)]
        victims = candidates[np.argsort(self._touched[candidates], kind="stable")[:count]]
        self._erase_buffers(victims)
        self._evicted_blocks += len(victims)

    def _erase_buffers(self, buf_indices: np.ndarray) -> None:
        """Erase blocks by buffer index, zeroing their voxels first (Open3D reuses buffers as they are)."""
        if not len(buf_indices):
            return
        o3c, hm = self._o3c, self._vbg.hashmap()
        idx = o3c.Tensor(np.asarray(buf_indices, dtype=np.int64)).to(self._device)
        keys = hm.key_tensor()[idx]
        for name in self._attrs:
            self._write_voxels(name, buf_indices, 0.0)
        self._touched[np.asarray(buf_indices)] = 0
        self._dirty.append(pack(keys.cpu().numpy().astype(np.int64)))
        hm.erase(keys)

    def _rebuild(self) -> None:
        hm = self._vbg.hashmap()
        self._erase_buffers(hm.active_buf_indices().to(self._o3c.int64).cpu().numpy())
        if self._seen is not None:
            self._seen.clear()
        first = self._frames_integrated - len(self._retained) + 1
        for i, (frame, beyond) in enumerate(self._retained):
            self._integrate_frame(frame, first + i, beyond)
        self._rebuild_pending = False

    # -- derived state -------------------------------------------------------------------------------
    def _sync(self) -> None:
        if self._rebuild_pending:
            self._rebuild()
        self._refresh_dirty()

    def _refresh_dirty(self) -> None:
        if self._dirty:
            coords = unpack(np.unique(np.concatenate(self._dirty)))
            self._dirty = []
            self._refresh_mirror(coords)

    def _block_flags(self, buf: np.ndarray, coords: np.ndarray) -> np.ndarray:
        """(n, R, R, R) uint8 flags indexed [x, y, z] for blocks at buffer indices ``buf``."""
        p = self.params
        tsdf, weight = self._read_voxels("tsdf", buf)[..., 0], self._read_voxels("weight", buf)[..., 0]
        # Open3D lays a block out with x fastest: [z, y, x]; ours is [x, y, z].
        tsdf, weight = tsdf.transpose(0, 3, 2, 1), weight.transpose(0, 3, 2, 1)
        R = p.block_resolution
        z_cells = coords[:, 2, None] * R + np.arange(R)[None, :]
        band = (z_cells >= self._band_cells[0]) & (z_cells <= self._band_cells[1])
        occupied = (tsdf < 0) & (weight > p.weight_threshold) & band[:, None, None, :]
        return np.where(weight > 0, _KNOWN, 0).astype(np.uint8) | np.where(occupied, _OCCUPIED, 0).astype(np.uint8)

    def _read_voxels(self, name: str, buf: np.ndarray) -> np.ndarray:
        """Copy of attribute ``name`` of the blocks at buffer indices ``buf``, (n, R, R, R, C)."""
        attr = self._vbg.attribute(name)
        if self._device.get_type() == self._o3c.Device.DeviceType.CPU:
            # A numpy view of the whole buffer, then a numpy gather: Open3D's own indexing by a
            # tensor of indices is ~200x slower (measured: 57 ms vs 0.2 ms for 123 blocks).
            return np.take(attr.numpy(), np.asarray(buf, dtype=np.int64), axis=0)
        idx = self._o3c.Tensor(np.asarray(buf, dtype=np.int64)).to(self._device)
        return attr[idx].cpu().numpy()

    def _write_voxels(self, name: str, buf: np.ndarray, values) -> None:
        """Set attribute ``name`` of the blocks at buffer indices ``buf`` (array or scalar)."""
        attr, buf = self._vbg.attribute(name), np.asarray(buf, dtype=np.int64)
        if self._device.get_type() == self._o3c.Device.DeviceType.CPU:
            attr.numpy()[buf] = values  # the view shares Open3D's memory
            return
        full = np.broadcast_to(np.asarray(values, dtype=np.float32), (len(buf),) + tuple(attr.shape[1:]))
        attr[self._o3c.Tensor(buf).to(self._device)] = self._o3c.Tensor(np.ascontiguousarray(full)).to(self._device)

    def _refresh_mirror(self, coords: np.ndarray) -> None:
        """Re-read the changed blocks from Open3D into the flag mirror; report obstacle changes."""
        o3c, R = self._o3c, self.params.block_resolution
        buf, found = self._vbg.hashmap().find(o3c.Tensor(coords.astype(np.int32)).to(self._device))
        buf, found = buf.to(o3c.int64).cpu().numpy(), found.cpu().numpy().astype(bool)
        new = np.zeros((len(coords), R, R, R), dtype=np.uint8)
        if found.any():
            new[found] = self._block_flags(buf[found], coords[found])
        slots = self._mirror.slots_of_blocks(coords)
        old = np.zeros_like(new)
        old[slots >= 0] = self._mirror.pool["flags"][slots[slots >= 0]]
        b, x, y, z = np.nonzero((old ^ new) & _OCCUPIED)
        if len(b):
            self._field.mark_dirty(coords[b] * R + np.stack([x, y, z], axis=1))
        nonempty = new.reshape(len(coords), -1).any(axis=1)
        self._mirror.remove_blocks(coords[~nonempty & (slots >= 0)])
        if nonempty.any():
            keep = self._mirror.ensure_blocks(coords[nonempty])
            self._mirror.pool["flags"][keep] = new[nonempty]

    def _obstacle_region(self, lo, shape) -> np.ndarray:
        return (self._mirror.region("flags", lo, shape) & _OCCUPIED) > 0

    def _known_cells(self, cells: np.ndarray) -> np.ndarray:
        near_surface = (self._mirror.get("flags", cells) & _KNOWN) > 0
        if self._seen is None:
            return near_surface
        return near_surface | self._seen.contains(cells * self.voxel_size_m)

    def _occupied_cells(self) -> np.ndarray:
        return self._mirror.nonzero_cells("flags", lambda f: (f & _OCCUPIED) > 0)

    # -- files -----------------------------------------------------------------------------------------
    def save(self, path: Path) -> Path:
        path = Path(path)
        self._sync()
        o3c, hm = self._o3c, self._vbg.hashmap()
        buf = hm.active_buf_indices().to(o3c.int64)
        arrays = {"format": np.array(_FORMAT), "params": np.array(self.params.model_dump_json()),
                  "frames_integrated": np.array(self._frames_integrated),
                  "block_keys": hm.key_tensor()[buf].cpu().numpy(),
                  "block_touched": self._touched[buf.cpu().numpy()]}
        for name in self._attrs:
            arrays[f"attr_{name}"] = self._read_voxels(name, buf.cpu().numpy())
        arrays.update(self._mirror.to_arrays("mirror_"))
        arrays.update(self._field.to_arrays("distance_"))
        if self._seen is not None:
            arrays.update(self._seen.store.to_arrays("seen_"))
        for i, (f, beyond) in enumerate(self._retained):
            arrays[f"window_beyond_{i}"] = beyond
            arrays[f"window_depth_{i}"] = f.depth_m
            arrays[f"window_pose_{i}"] = f.T_world_camera
            arrays[f"window_camera_{i}"] = np.array(json.dumps(f.camera.to_dict()))
            if f.color is not None:
                arrays[f"window_color_{i}"] = f.color
        arrays["window_count"] = np.array(len(self._retained))
        if self._recent is not None:
            arrays.update(self._recent.to_arrays("recent_"))
        save_npz(path, arrays)
        return path

    @classmethod
    def load(cls, path: Path, context: Optional[Context] = None) -> "TSDFMap":
        from mononav_core.camera import camera_from_dict

        path = Path(path)
        data = load_npz(path, "a tsdf map")
        fmt = str(data["format"])
        if fmt not in _READABLE:
            raise ValueError(f"{path}: format {fmt!r}, expected {_FORMAT!r}")
        try:
            m = cls(cls.Params(**json.loads(str(data["params"]))), context)
            o3c = m._o3c
            m._frames_integrated = int(data["frames_integrated"])
            keys = data["block_keys"]
            if len(keys):
                buf, _ = m._vbg.hashmap().activate(o3c.Tensor(keys.astype(np.int32)).to(m._device))
                idx = buf.to(o3c.int64)
                for name in m._attrs:
                    m._write_voxels(name, idx.cpu().numpy(), data[f"attr_{name}"])
                m._touched[idx.cpu().numpy()] = data["block_touched"]
            m._mirror.load_arrays(data, "mirror_")
            m._field.load_arrays(data, "distance_")
            if m._recent is not None:
                m._recent.load_arrays(data, "recent_")
            if m._seen is not None and "seen_coords" in data:
                m._seen.store.load_arrays(data, "seen_")
            for i in range(int(data["window_count"])):
                color = data[f"window_color_{i}"] if f"window_color_{i}" in data else None
                camera = camera_from_dict(json.loads(str(data[f"window_camera_{i}"])))
                depth = data[f"window_depth_{i}"]
                beyond = data[f"window_beyond_{i}"] if f"window_beyond_{i}" in data else np.zeros(depth.shape, dtype=bool)
                m._retained.append((CheckedFrame(depth, camera, data[f"window_pose_{i}"], color), beyond))
        except KeyError as exc:  # a file of this format without one of its members
            raise ValueError(f"{path}: damaged tsdf map file (member {exc} missing)") from None
        return m

    def export_ply(self, folder: Path, stem: str = "map") -> list[Path]:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self._sync()
        out = [write_ply_points(folder / f"{stem}_occupied.ply", self.occupied_points())]
        if self._vbg.hashmap().size() > 0:
            w = self.params.weight_threshold
            pcd = self._vbg.extract_point_cloud(w)
            if len(pcd.point.positions) > 0:
                out.append(_write_open3d(folder / f"{stem}_surface.ply",
                                         lambda tmp: self._o3d.t.io.write_point_cloud(str(tmp), pcd)))
                mesh = self._vbg.extract_triangle_mesh(w)
                out.append(_write_open3d(folder / f"{stem}_mesh.ply",
                                         lambda tmp: self._o3d.t.io.write_triangle_mesh(str(tmp), mesh)))
        return out

    @property
    def preallocated_bytes(self) -> int:
        p = self.params
        per_voxel = 4 * sum(self._channels[a] for a in self._attrs)
        return int(p.block_count * p.block_resolution**3 * per_voxel)

    def stats(self) -> dict:
        self._sync_all()
        hm = self._vbg.hashmap()
        out = {
            "backend": "tsdf",
            "occupied_cells": int(len(self._occupied_cells())),
            "known_cells": int(len(self._mirror.nonzero_cells("flags", lambda f: (f & _KNOWN) > 0))),
            "active_blocks": int(hm.size()),
            "block_count": int(self.params.block_count),
            "evicted_blocks": int(self._evicted_blocks),
            "preallocated_bytes": self.preallocated_bytes,
            "seen_cells": self._seen.cell_count if self._seen is not None else 0,
            "bytes": int(self.preallocated_bytes + self._mirror.nbytes + self._field.nbytes
                         + (self._seen.nbytes if self._seen is not None else 0)),
            "device": self.params.device,
            "carved_votes": int(self._carved_votes),
        }
        if self.params.carve_contradicted:
            e = self._envelope
            out["carve_envelope"] = {"knee_m": e.knee_m, "exponent": e.exponent, "scale_margin": round(e.scale_margin, 4),
                                     "margin_m": e.margin_m}
        out.update(self._common_stats())
        return out

    def close(self) -> None:
        self._retained.clear()
