"""Contract test suite for map backends.

Subclass :class:`MapBackendContract` in a test module and provide a ``map_factory`` fixture
returning a callable ``factory(**params) -> MapBackend`` (params override the backend's
defaults). Class attributes describe what the backend promises:

- ``frames_for_confidence``: how many integrations of one view make a surface an obstacle
  (1 for an occupancy grid; 4 for a TSDF with weight threshold 3, compared strictly);
- ``carves_free_space``: whether ``known`` is True in the free space a ray crossed;
- ``supports_unknown_occupied``: whether ``unknown: occupied`` is accepted (otherwise it must be
  refused with a ValueError naming the reason).

The scenes are rendered analytically (exact z-depth of planes and of an axis-aligned box room)
with a small camera, so the suite stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import pytest

from ..camera import PinholeCamera, RadTanCamera
from ..frames import T_BODY_CAMERA_FORWARD
from ..geometry import make_transform, pose_2d
from ..interfaces import MapBackend
from ..types import DepthImage

__all__ = ["CAMERA", "ROOM_LO", "ROOM_HI", "EYE_Z", "camera_pose", "box_room_depth", "wall_depth",
           "room_views", "wall_distance_inside", "snapshot", "assert_same", "MapBackendContract"]

CAMERA = PinholeCamera(width=96, height=72, fx=48.0, fy=48.0, cx=47.5, cy=35.5)  # 90 x 74 deg
# What the ``map_factory`` fixture returns: ``factory(**params) -> MapBackend``.
MapFactory = Callable[..., MapBackend[Any]]
ROOM_LO = np.array([-2.03, -1.98, 0.0])
ROOM_HI = np.array([2.97, 2.01, 2.6])
EYE_Z = 1.0


def camera_pose(x: float, y: float, z: float, yaw_rad: float) -> np.ndarray:
    """T_world_camera of a level forward camera at (x, y, z) heading ``yaw_rad``."""
    return pose_2d(x, y, z, yaw_rad) @ T_BODY_CAMERA_FORWARD


def box_room_depth(camera: PinholeCamera, T_world_camera: np.ndarray, lo: np.ndarray = ROOM_LO, hi: np.ndarray = ROOM_HI) -> np.ndarray:
    """Exact z-depth from inside the box [lo, hi] (walls, floor and ceiling)."""
    rays = camera.ray_directions()
    dirs = rays @ T_world_camera[:3, :3].T
    origin = T_world_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dirs > 0, (hi - origin) / dirs, np.where(dirs < 0, (lo - origin) / dirs, np.inf))
    return (t.min(axis=-1) * rays[..., 2]).astype(np.float32)


def wall_depth(camera: PinholeCamera, T_world_camera: np.ndarray, wall_x_m: float) -> np.ndarray:
    """Exact z-depth of the plane x = wall_x_m (NaN where the ray misses it)."""
    rays = camera.ray_directions()
    dirs = rays @ T_world_camera[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wall_x_m - T_world_camera[0, 3]) / dirs[..., 0]
    depth = t * rays[..., 2]
    return np.where(t > 0, depth, np.nan).astype(np.float32)


def room_views() -> list[np.ndarray]:
    """Eight yaws from two spots inside the room: every wall is seen head on."""
    out = []
    for x, y in ((0.1, 0.05), (0.9, -0.2)):
        for k in range(8):
            out.append(camera_pose(x, y, EYE_Z, k * np.pi / 4))
    return out


def wall_distance_inside(points: np.ndarray) -> np.ndarray:
    """Horizontal distance from points inside the room to its nearest wall."""
    return np.minimum(points[:, :2] - ROOM_LO[:2], ROOM_HI[:2] - points[:, :2]).min(axis=1)


def snapshot(map_: MapBackend[Any], probes: np.ndarray) -> dict[str, Any]:
    occ = map_.occupied_points()
    return {
        "stats": map_.stats(),
        "occupied": occ[np.lexsort(occ.T)] if len(occ) else occ,
        "clearance": map_.clearance(probes),
        "known": map_.known(probes),
    }


def assert_same(a: dict[str, Any], b: dict[str, Any], compare_bytes: bool = True) -> None:
    """Equal snapshots; ``compare_bytes=False`` ignores memory figures (allocation may differ after a load)."""
    keep: Callable[[str], bool] = (lambda k: True) if compare_bytes else (lambda k: not k.endswith("bytes"))
    assert {k: v for k, v in a["stats"].items() if keep(k)} == {k: v for k, v in b["stats"].items() if keep(k)}
    np.testing.assert_array_equal(a["occupied"], b["occupied"])
    np.testing.assert_array_equal(a["clearance"], b["clearance"])
    np.testing.assert_array_equal(a["known"], b["known"])


class MapBackendContract:
    frames_for_confidence: int = 1
    clearance_tolerance_voxels: float = 1.0
    camera: PinholeCamera = CAMERA  # a backend may need finer images (see its test module)
    carves_free_space: bool = True
    supports_unknown_occupied: bool = True

    @pytest.fixture
    def map_factory(self) -> MapFactory:
        raise NotImplementedError("subclasses provide map_factory(**params) -> MapBackend")

    # -- helpers ---------------------------------------------------------------------------------
    def fuse_room(self, map_: MapBackend[Any]) -> MapBackend[Any]:
        for T in room_views():
            depth = DepthImage(box_room_depth(self.camera, T), self.camera)
            for _ in range(self.frames_for_confidence):
                map_.integrate(depth, T)
        return map_

    def fuse_wall(self, map_: MapBackend[Any], wall_x_m: float, times: int | None = None, T: Optional[np.ndarray] = None) -> MapBackend[Any]:
        T = camera_pose(0.0, 0.0, EYE_Z, 0.0) if T is None else T
        depth = DepthImage(wall_depth(CAMERA, T, wall_x_m), CAMERA)
        for _ in range(self.frames_for_confidence if times is None else times):
            map_.integrate(depth, T)
        return map_

    @staticmethod
    def probes(n: int = 400, seed: int = 0) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return rng.uniform(ROOM_LO - 0.5, ROOM_HI + 0.5, size=(n, 3))

    # -- geometry --------------------------------------------------------------------------------
    def test_box_room_walls_within_one_voxel(self, map_factory: MapFactory) -> None:
        m = self.fuse_room(map_factory())
        v = m.voxel_size_m
        occ = m.occupied_points()
        assert len(occ) > 100
        inside = np.all((occ > ROOM_LO) & (occ < ROOM_HI), axis=1)
        # Cells inside the room are at most one voxel in front of a wall (a TSDF also marks the
        # truncation band behind the wall, which is outside the room).
        assert np.all(wall_distance_inside(occ[inside]) <= v + 1e-9)
        band_lo, band_hi = occ[:, 2].min(), occ[:, 2].max()
        assert band_lo > 0.0 + v and band_hi < ROOM_HI[2] - v, "floor or ceiling became obstacles"
        # The walls are covered: wall points at eye height have an occupied cell centre within a
        # voxel (a point on a wall is up to half a cell diagonal from the nearest cell centre; rays
        # grazing a wall may carve a few of its cells, so some may miss).
        t = np.linspace(0.05, 0.95, 40)
        walls = np.concatenate([
            np.stack([np.full_like(t, ROOM_LO[0]), ROOM_LO[1] + t * (ROOM_HI[1] - ROOM_LO[1]), np.full_like(t, EYE_Z)], 1),
            np.stack([np.full_like(t, ROOM_HI[0]), ROOM_LO[1] + t * (ROOM_HI[1] - ROOM_LO[1]), np.full_like(t, EYE_Z)], 1),
            np.stack([ROOM_LO[0] + t * (ROOM_HI[0] - ROOM_LO[0]), np.full_like(t, ROOM_LO[1]), np.full_like(t, EYE_Z)], 1),
            np.stack([ROOM_LO[0] + t * (ROOM_HI[0] - ROOM_LO[0]), np.full_like(t, ROOM_HI[1]), np.full_like(t, EYE_Z)], 1),
        ])
        assert np.mean(m.clearance(walls) <= v + 1e-9) >= 0.9

    def test_clearance_matches_analytic_distance(self, map_factory: MapFactory) -> None:
        m = self.fuse_room(map_factory())
        v = m.voxel_size_m
        rng = np.random.default_rng(1)
        pts = rng.uniform(ROOM_LO + [0.05, 0.05, 0.5], ROOM_HI - [0.05, 0.05, 1.0], size=(500, 3))
        expected = np.minimum(wall_distance_inside(pts), m.max_clearance_m)
        got = m.clearance(pts)
        assert got.shape == (500,) and got.dtype == np.float64
        np.testing.assert_allclose(got, expected, atol=self.clearance_tolerance_voxels * v + 1e-9)
        assert np.all(got <= m.max_clearance_m)
        centre = np.array([[0.47, 0.015, 1.2]])  # 2 m from every wall: capped
        assert m.clearance(centre)[0] == pytest.approx(m.max_clearance_m)

    def test_empty_map_is_clear(self, map_factory: MapFactory) -> None:
        m = map_factory()
        pts = self.probes(50)
        np.testing.assert_array_equal(m.clearance(pts), np.full(50, m.max_clearance_m))
        assert not m.known(pts).any()
        assert m.occupied_points().shape == (0, 3)
        assert m.max_clearance_m >= 1.0

    def test_wall_seen_from_one_side(self, map_factory: MapFactory) -> None:
        m = self.fuse_wall(map_factory(), 2.0)
        behind, front = np.array([[3.0, 0.0, EYE_Z]]), np.array([[1.0, 0.0, EYE_Z]])
        assert not m.known(behind)[0]
        assert m.clearance(front)[0] == pytest.approx(1.0, abs=m.voxel_size_m)
        if self.carves_free_space:
            assert m.known(front)[0]

    def test_unknown_occupied_blocks_unseen_space(self, map_factory: MapFactory) -> None:
        if not self.supports_unknown_occupied:
            with pytest.raises(ValueError, match="unknown"):
                map_factory(unknown="occupied")
            return
        m = self.fuse_wall(map_factory(unknown="occupied"), 2.0)
        free = self.fuse_wall(map_factory(unknown="free"), 2.0)
        assert m.unknown_policy == "occupied"
        unseen = np.array([[3.0, 0.0, EYE_Z], [0.0, 5.0, EYE_Z], [-2.0, 0.0, EYE_Z]])
        np.testing.assert_array_equal(m.clearance(unseen), 0.0)
        assert free.clearance(unseen)[1] == pytest.approx(free.max_clearance_m)
        seen = np.array([[1.0, 0.0, EYE_Z]])
        assert m.clearance(seen)[0] > 0.3  # the frustum and the wall are more than 0.3 m away

    def test_sliding_window_forgets(self, map_factory: MapFactory) -> None:
        n = self.frames_for_confidence
        m = map_factory(window_frames=n + 1)
        self.fuse_wall(m, 1.5, times=n)
        probe = np.array([[1.0, 0.0, EYE_Z]])
        assert m.clearance(probe)[0] == pytest.approx(0.5, abs=m.voxel_size_m)
        self.fuse_wall(m, 3.0, times=n + 1)  # the 1.5 m wall has left the window
        assert m.clearance(probe)[0] >= m.max_clearance_m - m.voxel_size_m
        occ = m.occupied_points()
        assert len(occ) and occ[:, 0].min() > 2.5

    # -- files -------------------------------------------------------------------------------------
    def test_save_load_round_trip(self, map_factory: MapFactory, tmp_path: Path) -> None:
        m = self.fuse_room(map_factory())
        path = m.save(tmp_path / "map.bin")
        assert path.exists()
        loaded = type(m).load(path)
        probes = self.probes(2000)
        assert_same(snapshot(m, probes), snapshot(loaded, probes), compare_bytes=False)
        # The loaded map keeps fusing like the original.
        for target in (m, loaded):
            self.fuse_wall(target, 1.2)
        assert_same(snapshot(m, probes), snapshot(loaded, probes), compare_bytes=False)

    def test_load_rejects_other_files(self, map_factory: MapFactory, tmp_path: Path) -> None:
        bad = tmp_path / "bad.bin"
        bad.write_bytes(b"not a map")
        with pytest.raises(ValueError, match="bad.bin"):
            type(map_factory()).load(bad)

    def test_stats_and_export(self, map_factory: MapFactory, tmp_path: Path) -> None:
        m = self.fuse_room(map_factory())
        stats = m.stats()
        assert stats["occupied_cells"] == len(m.occupied_points()) > 0
        assert isinstance(stats["bytes"], int) and stats["bytes"] > 0
        files = m.export_ply(tmp_path, "room")
        assert len(files) >= 2
        for f in files:
            assert f.exists() and f.suffix == ".ply" and f.read_bytes()[:3] == b"ply"

    # -- bad input -----------------------------------------------------------------------------------
    def test_bad_pixels_are_ignored(self, map_factory: MapFactory) -> None:
        T = camera_pose(0.0, 0.0, EYE_Z, 0.0)
        clean = wall_depth(CAMERA, T, 2.0)
        dirty = clean.copy()
        dirty[:10] = np.nan
        dirty[10:20] = np.inf
        dirty[20:30, :50] = 0.0
        dirty[20:30, 50:] = -1.0
        dirty[30:35] = -np.inf
        reference = clean.copy()
        reference[:35] = np.nan
        far = dirty.copy()
        far[35:40] = 100.0  # beyond depth_max: never a surface
        far_reference = clean.copy()
        far_reference[:40] = np.nan
        a, b, c, d = map_factory(), map_factory(), map_factory(), map_factory()
        for _ in range(self.frames_for_confidence):
            a.integrate(DepthImage(dirty, CAMERA), T)
            b.integrate(DepthImage(reference, CAMERA), T)
            c.integrate(DepthImage(far, CAMERA), T)
            d.integrate(DepthImage(far_reference, CAMERA), T)
        probes = self.probes(1000)
        sa, sb = snapshot(a, probes), snapshot(b, probes)
        sc, sd = snapshot(c, probes), snapshot(d, probes)
        assert len(sa["occupied"]) > 0
        np.testing.assert_array_equal(sa["occupied"], sb["occupied"])
        np.testing.assert_array_equal(sa["clearance"], sb["clearance"])
        np.testing.assert_array_equal(sa["known"], sb["known"])
        # A depth beyond depth_max_m adds no obstacle; a map may count its ray as seen up to
        # depth_max_m (the max-range rule of OctoMap-style mapping) but nothing else.
        np.testing.assert_array_equal(sc["occupied"], sd["occupied"])
        assert (sc["known"] | ~sd["known"]).all(), "a far pixel made observed space unknown"
        if c.unknown_policy == "free":
            np.testing.assert_array_equal(sc["clearance"], sd["clearance"])

    def test_all_invalid_frame_changes_nothing(self, map_factory: MapFactory) -> None:
        m = map_factory()
        m.integrate(DepthImage.invalid(CAMERA), camera_pose(0, 0, EYE_Z, 0))
        assert m.stats()["occupied_cells"] == 0
        assert not m.known(self.probes(50)).any()

    @pytest.mark.parametrize("case", [
        "nan_pose", "inf_pose", "scaled_pose", "mirrored_pose", "shape_pose", "bottom_row_pose",
        "not_depth_image", "size_mismatch", "distorted_camera", "color_shape", "color_dtype",
    ])
    def test_bad_input_rejected_and_map_unchanged(self, map_factory: MapFactory, case: str) -> None:
        m = self.fuse_wall(map_factory(), 2.0)
        probes = self.probes(300)
        before = snapshot(m, probes)
        T = camera_pose(0.5, 0.2, EYE_Z, 0.3)
        depth: Any = DepthImage(wall_depth(CAMERA, T, 1.5), CAMERA)  # some cases replace it with a wrong input
        color = None
        if case == "nan_pose":
            T = T.copy(); T[0, 3] = np.nan
        elif case == "inf_pose":
            T = T.copy(); T[1, 1] = np.inf
        elif case == "scaled_pose":
            T = T.copy(); T[:3, :3] *= 1.1
        elif case == "mirrored_pose":
            T = T @ make_transform(np.diag([1.0, 1.0, -1.0]))
        elif case == "shape_pose":
            T = T[:3]
        elif case == "bottom_row_pose":
            T = T.copy(); T[3, 0] = 0.5
        elif case == "not_depth_image":
            depth = depth.depth_m
        elif case == "size_mismatch":
            object.__setattr__(depth, "camera", CAMERA.scaled(48, 36))  # bypasses DepthImage's own check
        elif case == "distorted_camera":
            cam = RadTanCamera(CAMERA.width, CAMERA.height, CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy, k1=0.1)
            depth = DepthImage(depth.depth_m, cam)
        elif case == "color_shape":
            color = np.zeros((10, 10, 3), np.uint8)
        elif case == "color_dtype":
            color = np.zeros(CAMERA.shape + (3,), np.float32)
        with pytest.raises(ValueError):
            m.integrate(depth, T, color)
        assert_same(before, snapshot(m, probes))

    def test_bad_query_points_rejected(self, map_factory: MapFactory) -> None:
        m = map_factory()
        with pytest.raises(ValueError):
            m.clearance(np.zeros((4, 2)))
        with pytest.raises(ValueError):
            m.known(np.array([[np.nan, 0.0, 1.0]]))
        assert m.clearance(np.array([0.0, 0.0, 1.0])).shape == (1,)
