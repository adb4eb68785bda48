"""The lazy clearance field: exact against a from-scratch EDT, local, and kept across save/load."""

import numpy as np
import pytest
from scipy import ndimage

from mononav_core.testing.maps import CAMERA, EYE_Z, box_room_depth, camera_pose
from mononav_core.types import DepthImage
from mononav_maps.blockstore import unpack
from mononav_maps.clearance import ClearanceField
from mononav_maps.occupancy import OccupancyMap
from mononav_maps.tsdf import TSDFMap


class DenseWorld:
    """Obstacles in a dense bool grid over cells [lo, lo + shape); records what the field reads."""

    def __init__(self, lo, shape):
        self.lo = np.asarray(lo, dtype=np.int64)
        self.grid = np.zeros(tuple(shape), dtype=bool)
        self.reads: list[tuple[np.ndarray, np.ndarray]] = []

    def region(self, lo, shape):
        lo, shape = np.asarray(lo, dtype=np.int64), np.asarray(shape, dtype=np.int64)
        self.reads.append((lo.copy(), lo + shape))
        out = np.zeros(tuple(shape), dtype=bool)
        a = np.maximum(lo, self.lo)
        b = np.minimum(lo + shape, self.lo + self.grid.shape)
        if np.all(b > a):
            src = tuple(slice(int(x - o), int(y - o)) for x, y, o in zip(a, b, self.lo))
            dst = tuple(slice(int(x - o), int(y - o)) for x, y, o in zip(a, b, lo))
            out[dst] = self.grid[src]
        return out

    def set_box(self, field, lo_rel, hi_rel, value):
        """Set cells [lo_rel, hi_rel) of the grid and tell the field which cells changed."""
        sl = tuple(slice(int(a), int(b)) for a, b in zip(lo_rel, hi_rel))
        before = self.grid[sl].copy()
        self.grid[sl] = value
        changed = np.argwhere(before != self.grid[sl]) + np.asarray(lo_rel) + self.lo
        field.mark_dirty(changed)

    def exact(self, cap, voxel_size_m, pad):
        """Capped EDT of the whole grid padded by ``pad`` cells (scipy, from scratch)."""
        padded = np.pad(self.grid, pad)
        if not padded.any():
            return np.full(padded.shape, cap)
        return np.minimum(ndimage.distance_transform_edt(~padded, sampling=voxel_size_m), cap)


@pytest.mark.parametrize("voxel_size_m, max_clearance_m", [(0.1, 0.75), (3.0 / 64.0, 1.0)])
def test_lazy_field_equals_full_recompute_after_random_changes(voxel_size_m, max_clearance_m):
    rng = np.random.default_rng(7)
    z_band = (2, 29)
    world = DenseWorld((-30, -20, 0), (70, 50, 32))
    field = ClearanceField(voxel_size_m, max_clearance_m, z_band, world.region)
    shape = np.array(world.grid.shape)
    for step in range(30):
        lo = rng.integers(0, shape - 2)
        hi = np.minimum(lo + rng.integers(1, 12, size=3), shape)
        lo[2], hi[2] = max(lo[2], z_band[0]), min(hi[2], z_band[1] + 1)  # obstacles only in the band
        if hi[2] > lo[2]:
            world.set_box(field, lo, hi, bool(rng.random() < 0.7))
        if step % 3 == 0:  # a few queries in between refresh parts of the field
            field.distance(rng.uniform(world.lo, world.lo + shape, size=(40, 3)) * voxel_size_m)
    R = field.radius_cells
    exact = world.exact(max_clearance_m, voxel_size_m, R)
    axes = [np.arange(world.lo[i] - R, world.lo[i] + shape[i] + R) for i in range(3)]
    cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    got = field.distance_at_cells(cells).reshape(exact.shape)
    np.testing.assert_allclose(got, exact.astype(np.float32), rtol=0, atol=1e-6)
    assert len(field.stale_blocks()) == 0  # reading every cell refreshed every stale block
    # And through the query planners call: a lower bound of the exact distance, exact at centres.
    pts = rng.uniform(world.lo, world.lo + shape, size=(500, 3)) * voxel_size_m
    exact_pts = _brute_force_clearance(np.argwhere(world.grid) + world.lo, voxel_size_m, max_clearance_m, pts)
    got = field.distance(pts)
    assert np.all(got <= exact_pts + 1e-12)
    assert np.all(got >= exact_pts - voxel_size_m) and np.mean(exact_pts - got) < 0.1 * voxel_size_m
    centres = cells[::7].astype(np.float64) * voxel_size_m
    np.testing.assert_allclose(field.distance(centres), field.distance_at_cells(cells[::7]), atol=1e-6)


def _brute_force_clearance(occupied_cells, voxel_size_m, cap, points):
    """Distance from points to the nearest occupied cell centre (cKDTree), capped."""
    from scipy.spatial import cKDTree

    if not len(occupied_cells):
        return np.full(len(points), cap)
    d, _ = cKDTree(np.asarray(occupied_cells, np.float64) * voxel_size_m).query(points)
    return np.minimum(d, cap)


@pytest.mark.parametrize("seed", range(6))
def test_clearance_never_exceeds_brute_force_distance_on_random_maps(seed):
    """Property (issue 16, 4a): between cell centres the field never reads more than the exact
    distance to the same occupied cells, and not much less (it stays useful)."""
    rng = np.random.default_rng(100 + seed)
    voxel_size_m = float(rng.choice([0.05, 3.0 / 64.0, 0.1]))
    cap = float(rng.uniform(0.3, 1.0))
    world = DenseWorld((-10, -10, 0), (30, 30, 24))
    world.grid[:] = rng.random(world.grid.shape) < rng.choice([0.002, 0.01, 0.05])  # scattered cells
    world.grid[:, :, :2] = world.grid[:, :, 22:] = False
    field = ClearanceField(voxel_size_m, cap, (2, 21), world.region)
    field.mark_dirty(np.argwhere(world.grid) + world.lo)
    occupied = np.argwhere(world.grid) + world.lo
    # Random points, plus the worst case of interpolation: cube centres next to an obstacle cell.
    pts = rng.uniform(world.lo + 2, world.lo + np.array(world.grid.shape) - 2, size=(4000, 3))
    near = occupied[rng.integers(0, len(occupied), 500)] + rng.choice([-0.5, 0.5], size=(500, 3))
    pts = np.concatenate([pts, near + rng.normal(0, 0.05, size=(500, 3))]) * voxel_size_m
    exact = _brute_force_clearance(occupied, voxel_size_m, cap, pts)
    got = field.distance(pts)
    assert np.all(got <= exact + 1e-12), float(np.max(got - exact))
    print(f"voxel {voxel_size_m:.4f} m: exact - bound max {np.max(exact - got) / voxel_size_m:.3f}, "
          f"mean {np.mean(exact - got) / voxel_size_m:.4f} cell")
    assert np.all(got >= exact - voxel_size_m)  # conservative by less than a cell
    assert np.mean(exact - got) < 0.25 * voxel_size_m


def test_clearance_bound_is_tight_near_a_wall_and_capped_far_away():
    v, cap = 0.05, 0.6
    world = DenseWorld((-20, -20, 0), (40, 40, 30))
    world.grid[25, :, 2:28] = True  # a wall at x = 0.25 m
    field = ClearanceField(v, cap, (2, 27), world.region)
    field.mark_dirty(np.argwhere(world.grid) + world.lo)
    x = np.linspace(-0.5, 0.2, 50)
    pts = np.stack([x, np.full_like(x, 0.013), np.full_like(x, 0.5)], axis=1)  # between centres in y
    exact = _brute_force_clearance(np.argwhere(world.grid) + world.lo, v, cap, pts)
    got = field.distance(pts)
    assert np.all(got <= exact) and np.all(got >= exact - 0.3 * v)
    assert np.all(got[exact > 0.3] >= exact[exact > 0.3] - 0.06 * v)  # the curvature term: 3 mm
    centres = np.array([[-0.2, 0.0, 0.5], [0.2, 0.05, 0.45]])
    np.testing.assert_allclose(field.distance(centres), [0.45, 0.05], atol=1e-6)
    assert field.distance(np.array([[-0.37, 0.0, 0.5]]))[0] == cap  # 0.62 m from the wall


def test_stale_region_far_from_queries_is_never_computed():
    v, cap = 0.1, 0.8
    world = DenseWorld((-20, -20, 0), (400, 40, 20))
    field = ClearanceField(v, cap, (1, 18), world.region)
    world.set_box(field, (10, 5, 2), (20, 8, 15), True)    # near the queries (x ~ -1 .. 0 m)
    world.set_box(field, (350, 5, 2), (360, 8, 15), True)  # 33 m away
    far_stale = unpack(field.stale_blocks())
    far_stale = far_stale[far_stale[:, 0] * 8 > 300]
    assert len(far_stale) > 0
    d = field.distance(np.array([[-0.5, -1.2, 0.8], [0.0, -1.0, 0.8]]))
    assert np.all(d < cap)
    # No read of the obstacles reached the far wall, no far block was computed, and the far
    # blocks are still stale (they would be computed only if a query read them).
    assert world.reads and max(int(hi[0]) for _, hi in world.reads) < 300
    stored = field.store.block_coords()
    assert len(stored) and stored[:, 0].max() * 8 < 300
    still = unpack(field.stale_blocks())
    assert len(still[still[:, 0] * 8 > 300]) == len(far_stale)
    # The far wall answers exactly when asked, like everything else.
    exact = world.exact(cap, v, field.radius_cells)
    cell = np.array([344, -10, 8])  # the far wall holds cells x 330..339, y -15..-13, z 2..14
    far = field.distance(cell[None].astype(float) * v)[0]
    assert far == pytest.approx(float(exact[tuple(cell - world.lo + field.radius_cells)]), abs=1e-6)
    assert far == pytest.approx(np.hypot(5, 3) * v, abs=1e-6)


def _fill_room(m, views, camera, times):
    for T in views:
        depth = DepthImage(box_room_depth(camera, T), camera)
        for _ in range(times):
            m.integrate(depth, T)


def _exact_map_field(m, cells):
    """Capped distance from cells to the map's obstacles, from scratch (scipy EDT)."""
    v, cap = m.voxel_size_m, m.max_clearance_m
    occ = np.round(m.occupied_points() / v).astype(np.int64)
    R = m._field.radius_cells
    lo = np.minimum(occ.min(axis=0), cells.min(axis=0)) - R
    hi = np.maximum(occ.max(axis=0), cells.max(axis=0)) + R + 1
    grid = np.ones(tuple(hi - lo), dtype=bool)
    grid[tuple((occ - lo).T)] = False
    d = np.minimum(ndimage.distance_transform_edt(grid, sampling=v), cap)
    return d[tuple((cells - lo).T)]


@pytest.mark.parametrize("backend", ["occupancy", "tsdf"])
def test_map_field_matches_full_edt_after_frames_and_queries(backend):
    if backend == "occupancy":
        m, times, camera = OccupancyMap(OccupancyMap.Params(ray_stride_px=2)), 1, CAMERA
    else:
        m, times, camera = TSDFMap(TSDFMap.Params(block_count=600, color=False)), 4, CAMERA
    rng = np.random.default_rng(2)
    views = [camera_pose(0.1, 0.05, EYE_Z, k * np.pi / 2) for k in range(4)]
    for k, T in enumerate(views):
        _fill_room(m, [T], camera, times)
        m.clearance(rng.uniform([-1, -1, 0.5], [1.5, 1, 1.5], size=(60, 3)))  # partial refreshes
    # Later views carve or confirm what earlier ones saw, so obstacles also disappear.
    assert len(m.occupied_points()) > 100
    cells = np.stack(np.meshgrid(np.arange(-50, 70, 3), np.arange(-50, 50, 3), np.arange(0, 50, 3), indexing="ij"), -1).reshape(-1, 3)
    got = m._field.distance_at_cells(cells)
    assert 0.1 < np.mean(got < m.max_clearance_m) < 0.9  # the probes see both near and far cells
    np.testing.assert_allclose(got, _exact_map_field(m, cells).astype(np.float32), atol=1e-6)


def test_occupancy_window_changes_are_tracked_exactly():
    m = OccupancyMap(OccupancyMap.Params(ray_stride_px=2, window_frames=2))
    from mononav_core.testing.maps import wall_depth

    rng = np.random.default_rng(4)
    for x in (1.5, 2.5, 1.8, 3.0, 2.2):
        T = camera_pose(0, rng.uniform(-0.3, 0.3), EYE_Z, rng.uniform(-0.3, 0.3))
        m.integrate(DepthImage(wall_depth(CAMERA, T, x), CAMERA), T)
        m.clearance(rng.uniform([0, -1, 0.5], [2, 1, 1.5], size=(30, 3)))
    cells = np.stack(np.meshgrid(np.arange(-5, 80, 2), np.arange(-40, 40, 2), np.arange(0, 50, 2), indexing="ij"), -1).reshape(-1, 3)
    np.testing.assert_allclose(m._field.distance_at_cells(cells), _exact_map_field(m, cells).astype(np.float32), atol=1e-6)


@pytest.mark.parametrize("backend", ["occupancy", "tsdf"])
def test_save_load_keeps_a_partly_computed_field(backend, tmp_path):
    if backend == "occupancy":
        m, times = OccupancyMap(OccupancyMap.Params(ray_stride_px=2)), 1
    else:
        m, times = TSDFMap(TSDFMap.Params(block_count=600, color=False)), 4
    _fill_room(m, [camera_pose(0.1, 0.05, EYE_Z, 0.0), camera_pose(0.1, 0.05, EYE_Z, np.pi)], CAMERA, times)
    m.clearance(np.array([[2.5, 0.0, 1.0]]))  # near a wall: computes a few blocks, leaves the rest stale
    assert len(m._field.stale_blocks()) > 100 and len(m._field.store) > 0  # partly computed
    loaded = type(m).load(m.save(tmp_path / "map.npz"))
    np.testing.assert_array_equal(loaded._field.stale_blocks(), m._field.stale_blocks())
    rng = np.random.default_rng(5)
    q = rng.uniform([-2.5, -2.5, 0.0], [3.5, 2.5, 2.5], size=(3000, 3))
    np.testing.assert_array_equal(loaded.clearance(q), m.clearance(q))
