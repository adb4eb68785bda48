"""The occupancy map's integration against the algorithm it replaced (kept here, and only here,
as the reference): every ray sampled one voxel apart, cells de-duplicated by sorting.

``reference_hit_and_free`` and ``ReferenceOccupancy`` are also what bench/bench_occupancy_peer.py
measures agreement against.
"""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.testing.maps import CAMERA, EYE_Z, box_room_depth, camera_pose
from mononav_core.types import DepthImage
from mononav_maps.blockstore import cells_of_points, pack, unpack
from mononav_maps.inputs import check_frame
from mononav_maps.occupancy import OccupancyMap, _logodds
from mononav_maps.rays import hit_and_free_cells


def reference_hit_and_free(frame, stride_px: int, voxel_size_m: float):
    """Packed keys of the hit cells and of the crossed cells (minus the hit ones): the code the
    occupancy backend used before issue 19, verbatim in what it computes."""
    s = int(stride_px)
    off = s // 2
    depth = frame.depth_m[off::s, off::s]
    rays_camera = frame.camera.ray_directions()[off::s, off::s]
    valid = depth > 0
    rays_camera = rays_camera[valid]
    range_m = depth[valid].astype(np.float64) / rays_camera[:, 2]
    R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    origin, dirs = t.copy(), rays_camera @ R.T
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
    tt = (np.arange(total) - starts + 0.5) * voxel_size_m
    samples = origin + dirs[ray] * tt[:, None]
    free = np.unique(pack(cells_of_points(samples, voxel_size_m)))
    free = free[~np.isin(free, hits, assume_unique=True)]
    return hits, free


class ReferenceOccupancy:
    """The reference map without window or block limit: clamped integer log-odds per cell."""

    def __init__(self, params: OccupancyMap.Params):
        self.p = params
        self.l_hit, self.l_miss = _logodds(params.hit_probability), _logodds(params.miss_probability)
        self.l_min, self.l_max = _logodds(params.clamp_min_probability), _logodds(params.clamp_max_probability)
        self.l_occ = _logodds(params.occupied_probability)
        self.keys = np.zeros(0, dtype=np.int64)
        self.logodds = np.zeros(0, dtype=np.int64)

    def integrate(self, depth: DepthImage, T_world_camera) -> None:
        frame = check_frame(depth, T_world_camera, None, self.p.depth_max_m)
        hits, free = reference_hit_and_free(frame, self.p.ray_stride_px, self.p.voxel_size_m)
        keys = np.union1d(self.keys, np.concatenate([hits, free]))
        logodds = np.zeros(len(keys), dtype=np.int64)
        logodds[np.searchsorted(keys, self.keys)] = self.logodds
        for k, d in ((hits, self.l_hit), (free, self.l_miss)):
            i = np.searchsorted(keys, k)
            logodds[i] = np.clip(logodds[i] + d, self.l_min, self.l_max)
        self.keys, self.logodds = keys, logodds

    def cell_states(self):
        """(packed keys, occupied) of the known cells."""
        return self.keys, self.logodds > self.l_occ


def agreement(cells_a, occ_a, keys_b, occ_b) -> dict:
    """Cell-state agreement of two maps over the cells either knows (unknown/free/occupied)."""
    ka = pack(cells_a)
    union = np.union1d(ka, keys_b)
    sa = np.zeros(len(union), np.int8)
    sb = np.zeros(len(union), np.int8)
    sa[np.searchsorted(union, ka)] = np.where(occ_a, 2, 1)
    sb[np.searchsorted(union, keys_b)] = np.where(occ_b, 2, 1)
    return {"cells": len(union), "agree": float(np.mean(sa == sb)) if len(union) else 1.0,
            "only_b_known": int(np.sum((sa == 0) & (sb > 0))), "only_a_known": int(np.sum((sa > 0) & (sb == 0))),
            "a_occ_b_free": int(np.sum((sa == 2) & (sb == 1))), "a_free_b_occ": int(np.sum((sa == 1) & (sb == 2)))}


def _room_frames(camera, n: int = 6):
    out = []
    for k in range(n):
        T = camera_pose(0.3 * np.cos(k), 0.2 * np.sin(k), EYE_Z + 0.1 * np.sin(2 * k), k * np.pi / 3)
        depth = box_room_depth(camera, T)
        depth[5:9, 20:30] = np.nan  # a hole of invalid pixels
        out.append((DepthImage(depth, camera), T))
    return out


CAM_BIG = PinholeCamera(width=320, height=240, fx=262.5, fy=262.5, cx=159.5, cy=119.5)


@pytest.mark.parametrize("stride", [1, 3])
def test_exact_rule_gives_the_reference_cells(stride):
    """coarse_carving off: the same hit and free cells as the old code, frame by frame."""
    for depth, T in _room_frames(CAMERA, 3):
        frame = check_frame(depth, T, None, 7.0)
        ref_hits, ref_free = reference_hit_and_free(frame, stride, 0.05)
        hits, free = hit_and_free_cells(frame, stride, 0.05, coarse=False)
        np.testing.assert_array_equal(np.sort(pack(hits)), ref_hits)
        np.testing.assert_array_equal(np.sort(pack(free)), ref_free)


@pytest.mark.parametrize("stride", [1, 8])
def test_coarse_carving_is_a_subset_of_the_exact_rule_and_misses_little(stride):
    """Coarse carving never frees a cell the exact rule keeps unknown or hit (it only samples real
    rays short of their own hit), and misses under 1 % of the free cells of one 320x240 frame."""
    for depth, T in _room_frames(CAM_BIG, 2):
        frame = check_frame(depth, T, None, 7.0)
        ref_hits, ref_free = reference_hit_and_free(frame, stride, 0.05)
        hits, free = hit_and_free_cells(frame, stride, 0.05, coarse=True)
        np.testing.assert_array_equal(np.sort(pack(hits)), ref_hits)
        free_keys = pack(free)
        assert np.all(np.isin(free_keys, ref_free)), "coarse carving freed a cell the exact rule does not"
        missed = 1.0 - len(free_keys) / len(ref_free)
        assert missed < 0.01, f"coarse carving missed {missed:.2%} of the free cells"


@pytest.mark.parametrize("coarse, stride, floor", [(False, 4, 1.0), (True, 4, 0.995), (True, 1, 0.995)])
def test_map_agrees_with_the_reference_map(coarse, stride, floor):
    """Whole maps after several frames: cell states (unknown, free, occupied) agree with the
    reference on >= 99.5 % of the cells either knows (all of them with the exact rule)."""
    params = OccupancyMap.Params(ray_stride_px=stride, coarse_carving=coarse)
    ours, ref = OccupancyMap(params), ReferenceOccupancy(params)
    for depth, T in _room_frames(CAM_BIG, 5):
        ours.integrate(depth, T)
        ref.integrate(depth, T)
    cells, occ = ours.known_cell_states()
    a = agreement(cells, occ, *ref.cell_states())
    assert a["agree"] >= floor, a
    assert a["only_a_known"] == 0 and a["a_free_b_occ"] == 0, a  # nothing freed that the reference does not free


def test_dense_and_sorted_cell_sets_agree(monkeypatch):
    """The byte-grid de-duplication and its sorting fallback (boxes too large) give the same cells."""
    import mononav_maps.rays as rays

    depth, T = _room_frames(CAMERA, 1)[0]
    frame = check_frame(depth, T, None, 7.0)
    dense = rays.hit_and_free_cells(frame, 2, 0.05)
    monkeypatch.setattr(rays, "_DENSE_MAX_CELLS", 0)
    sparse = rays.hit_and_free_cells(frame, 2, 0.05)
    for a, b in zip(dense, sparse):
        np.testing.assert_array_equal(np.sort(pack(a)), np.sort(pack(b)))
    assert len(unpack(pack(dense[1]))) > 1000


def test_two_bytes_per_cell_without_window_and_v1_files_still_load(tmp_path):
    """Without a window a cell is one int16; a map saved in the v1 layout (int32 log-odds and
    count) loads with the same cell states and queries."""
    m = OccupancyMap(OccupancyMap.Params(ray_stride_px=2))
    for depth, T in _room_frames(CAMERA, 3):
        m.integrate(depth, T)
    assert m._store.block_bytes == 2 * 8**3
    cells, occ = m.known_cell_states()
    path = m.save(tmp_path / "v2")
    data = dict(np.load(path))
    raw = data["cells_logodds"]
    data["format"] = np.array("mononav-occupancy-v1")
    data["cells_count"] = (raw != -32768).astype(np.int32)
    data["cells_logodds"] = np.where(raw != -32768, raw, 0).astype(np.int32)
    np.savez(tmp_path / "v1.npz", **data)
    old = OccupancyMap.load(tmp_path / "v1.npz")
    c2, o2 = old.known_cell_states()
    np.testing.assert_array_equal(np.sort(pack(cells)), np.sort(pack(c2)))
    np.testing.assert_array_equal(occ[np.argsort(pack(cells))], o2[np.argsort(pack(c2))])
    probes = np.random.default_rng(0).uniform([-2, -2, 0.2], [3, 2, 2.4], size=(200, 3))
    np.testing.assert_array_equal(old.probability(probes), m.probability(probes))
    np.testing.assert_array_equal(old.clearance(probes), m.clearance(probes))
