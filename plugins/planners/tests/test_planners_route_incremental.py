"""The route from the planar obstacle cache (mononav_planners.planar_obstacles) equals the route
from the full scan of ``occupied_points()`` (the way before it), on generated maps and while a
map changes frame by frame; changes far from the route's box cost no recomputation."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, box_room_depth, camera_pose
from mononav_core.types import DepthImage
from mononav_maps.occupancy import OccupancyMap
from mononav_planners.planar_obstacles import cache_for
from mononav_planners.route import plan_route

FIELDS = ("lower_xy_m", "free", "known", "reached", "value_m", "route_xy_m", "target_xy_m")


def assert_same_route(a, b, what=""):
    assert (a is None) == (b is None), what
    if a is None:
        return
    assert a.kind == b.kind and a.cell_m == b.cell_m, what
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), f"{what}: {name} differs"


def both(m, start, goal, height, c, **kw):
    return (plan_route(m, np.asarray(start), np.asarray(goal), height, c, **kw),
            plan_route(m, np.asarray(start), np.asarray(goal), height, c, full_scan=True, **kw))


def random_map(seed: int, voxel: float, unknown: str = "free") -> OccupancyMap:
    """Walls and boxes of random sizes and heights in a 12 x 8 m area, the middle observed."""
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(12):
        lo = rng.uniform([-2.0, -4.0, 0.0], [10.0, 4.0, 1.0])
        size = rng.uniform([0.05, 0.05, 0.1], [1.5, 1.5, 1.5])
        axes = [np.arange(a, a + s, voxel) for a, s in zip(lo, size)]
        parts.append(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3))
    known = (np.array([-1.0, -3.0, 0.0]), np.array([rng.uniform(4.0, 9.0), 3.0, 1.5]))
    params = OccupancyMap.Params(voxel_size_m=voxel, unknown=unknown)
    return OccupancyMap.from_occupied_points(np.concatenate(parts), params, known_box=known)


@pytest.mark.parametrize("seed", range(4))
def test_cached_route_equals_the_full_scan_on_random_maps(seed):
    rng = np.random.default_rng(100 + seed)
    m = random_map(seed, voxel=[0.05, 3.0 / 64.0][seed % 2], unknown=["free", "occupied"][seed // 2])
    for k in range(6):
        start = rng.uniform([-0.5, -2.0], [1.0, 2.0])
        goal = rng.uniform([5.0, -3.0], [11.0, 3.0])
        height, c = rng.uniform(0.2, 1.2), rng.choice([0.2, 0.35, 0.5])
        cell = rng.choice([0.1, 0.13, 0.25])
        new, old = both(m, start, goal, height, c, cell_m=cell, own_space_xy_m=start[None], goal_radius_m=0.5)
        assert_same_route(new, old, f"seed {seed} case {k}")
    # Coarsened grids too (max_cells below the box).
    new, old = both(m, [0.0, 0.0], [9.0, 2.0], 0.4, 0.3, cell_m=0.05, max_cells=3000)
    assert_same_route(new, old, "coarsened")


def _occupied_columns(m, lo, hi, height, reach):
    """The (i, j) columns of occupied_points() in [lo, hi] within reach of the height (the old way)."""
    cells = np.rint(m.occupied_points() / m.voxel_size_m).astype(np.int64)
    z = cells[:, 2].astype(np.float64) * m.voxel_size_m
    cells = cells[np.abs(z - height) <= reach]
    inside = np.all((cells[:, :2] >= lo) & (cells[:, :2] <= hi), axis=1)
    return np.unique(cells[inside, :2], axis=0)


@pytest.mark.parametrize("kind", ["occupancy", "occupancy-unknown-occupied", "occupancy-window", "tsdf", "tsdf-recent"])
def test_cache_follows_the_map_frame_by_frame(kind):
    if kind.startswith("tsdf"):
        from mononav_maps.tsdf import TSDFMap

        extra = {"recent_obstacles_path_m": 2.0} if kind == "tsdf-recent" else {}
        m, times = TSDFMap(TSDFMap.Params(block_count=800, color=False, **extra)), 4
    else:
        extra = {"unknown": "occupied"} if kind == "occupancy-unknown-occupied" else {}
        if kind == "occupancy-window":
            extra = {"window_frames": 2}  # frames leave the window: cells turn free or unknown again
        m, times = OccupancyMap(OccupancyMap.Params(ray_stride_px=2, **extra)), 1
    cache = cache_for(m)
    assert cache is not None and cache_for(m) is cache
    lo, hi = np.array([-50, -45]), np.array([70, 45])
    # A room seen from two spots and eight headings: walls appear (and, windowed, leave) view by view.
    for x, y in ((0.1, 0.05), (0.9, -0.2)):
        for k in range(8):
            T = camera_pose(x, y, 1.0, k * np.pi / 4)
            for _ in range(times):
                m.integrate(DepthImage(box_room_depth(CAMERA, T), CAMERA), T)
            for height, reach in ((1.0, 0.5), (0.4, 0.2)):
                got = cache.columns(m, lo, hi, cache.z_mask(height, reach))
                want = _occupied_columns(m, lo, hi, height, reach)
                assert np.array_equal(np.unique(got, axis=0), want), (kind, x, k, height)
            new, old = both(m, [x, y], [2.5, 1.5], 1.0, 0.3, cell_m=0.1, margin_m=1.0, own_space_xy_m=np.array([[x, y]]))
            assert_same_route(new, old, f"{kind} view {x} {k}")


def test_changes_far_from_the_box_cost_nothing_and_near_ones_only_their_tiles():
    voxel = 0.05
    m = OccupancyMap(OccupancyMap.Params(voxel_size_m=voxel, ray_stride_px=2))
    T = camera_pose(0.1, 0.05, 1.0, 0.0)
    m.integrate(DepthImage(box_room_depth(CAMERA, T), CAMERA), T)
    cache = cache_for(m)
    args = ([0.1, 0.05], [2.5, 0.5], 1.0, 0.3)
    assert_same_route(*both(m, *args, cell_m=0.1))
    computed = cache.tiles_computed
    assert computed > 0
    # The same room 40 m away: the map changes, but not under the route's box.
    shift = np.array([40.0, 0.0, 0.0])
    far = camera_pose(40.1, 0.05, 1.0, 0.0)
    m.integrate(DepthImage(box_room_depth(CAMERA, far, lo=np.array([-2.03, -1.98, 0.0]) + shift,
                                          hi=np.array([2.97, 2.01, 2.6]) + shift), CAMERA), far)
    new, old = both(m, *args, cell_m=0.1)
    assert_same_route(new, old, "after a far change")
    assert cache.tiles_computed == computed, "a change outside the box recomputed tiles"
    # A frame inside the box: only the tiles under its changed blocks are recomputed.
    near = camera_pose(0.1, 0.05, 1.0, np.pi / 2)
    m.integrate(DepthImage(box_room_depth(CAMERA, near), CAMERA), near)
    new, old = both(m, *args, cell_m=0.1)
    assert_same_route(new, old, "after a near change")
    assert 0 < cache.tiles_computed - computed < computed


def test_maps_without_a_change_log_are_read_the_old_way():
    from mononav_core.testing.fakes import PointSetMap, wall_points

    m = PointSetMap(wall_points((3.0, -3.0), (3.0, 1.0)))
    assert cache_for(m) is None
    new, old = both(m, [0.0, 0.0], [6.0, 0.0], 0.4, 0.5, cell_m=0.1)
    assert_same_route(new, old)


def test_a_box_too_large_for_the_cache_is_read_the_old_way(monkeypatch):
    from mononav_planners import route as route_module

    m = random_map(7, voxel=0.05)
    cache = cache_for(m)
    before = cache.tiles_computed
    monkeypatch.setattr(route_module, "MAX_CACHED_COLUMNS", 1000)
    new, old = both(m, [0.0, 0.0], [9.0, 2.0], 0.4, 0.3, cell_m=0.1)
    assert_same_route(new, old, "large box")
    assert cache.tiles_computed == before, "the cache was read for a box above MAX_CACHED_COLUMNS"
