"""The recent-obstacle layer: a head-on wall fused under drifting odometry is kept clear of where
the last frames saw it, on both voxel maps, and the clearance stays a lower bound."""

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, EYE_Z, camera_pose, wall_depth
from mononav_core.types import DepthImage
from mononav_maps.occupancy import OccupancyMap
from mononav_maps.tsdf import TSDFMap

WALL_X_M = 8.0  # a head-on wall, true position
SCALE = 0.93  # odometry under-reports forward motion by 7 % (the simulator's dead end drifted 0.51 m in 7.9 m)


def _make(kind, **params):
    if kind == "tsdf":
        params.setdefault("block_count", 1500)
        return TSDFMap(TSDFMap.Params(**params))
    return OccupancyMap(OccupancyMap.Params(**params))


def _near_too_far(depth_m):
    """The near-field law of the oracle's ZoeDepth-like profile (oracle.py): nearer than the knee
    k = 2.01 m a depth g reads k (g / k)^0.353 (0.5 m reads 1.23 m), at most 3.41 g."""
    k, c = 2.01, 0.353
    return np.where(depth_m < k, np.minimum(k * (depth_m / k) ** c, 3.41 * depth_m), depth_m).astype(np.float32)


def _fly_toward_wall(m, stop_true_x_m, near_too_far=False):
    """Frames every 0.125 m of true flight from x = 2 m to ``stop_true_x_m``, each seeing the wall at
    its true distance (or as the near-field law reads it) and fused at the drifting estimated pose.
    Returns the last (true, estimated) x."""
    camera = CAMERA.scaled(192, 144)
    for true_x in np.arange(2.0, stop_true_x_m + 1e-9, 0.125):
        est_x = SCALE * true_x
        depth = wall_depth(camera, camera_pose(0, 0, EYE_Z, 0), WALL_X_M - true_x)
        if near_too_far:
            depth = _near_too_far(depth)
        m.integrate(DepthImage(depth, camera), camera_pose(est_x, 0, EYE_Z, 0))
    return float(true_x), float(est_x)


@pytest.mark.parametrize("kind", ["tsdf", "occupancy"])
def test_drifted_head_on_wall_is_kept_clear_where_the_last_frames_saw_it(kind):
    fused_only, layered = _make(kind), _make(kind, recent_obstacles_path_m=0.5)
    true_x, est_x = _fly_toward_wall(fused_only, 7.25)
    assert _fly_toward_wall(layered, 7.25) == (true_x, est_x)
    here = np.array([[est_x, 0.0, EYE_Z]])
    true_clearance = WALL_X_M - true_x  # 0.75 m
    if kind == "tsdf":
        # The TSDF alone puts the wall near where the early frames saw it: far more than the truth
        # (many older observations outweigh the recent ones). The occupancy map's clamped log-odds
        # let a few hits turn seen-free cells occupied, so it follows the recent frames by itself.
        assert fused_only.clearance(here)[0] > true_clearance + 0.1
    # With the last frames, the wall is where they saw it: at most the truth, within a cell and
    # the drift of the last 4 frames (0.5 m flown x 7 %).
    d = layered.clearance(here)[0]
    assert d <= true_clearance + 0.05
    assert d >= true_clearance - 0.05 - 0.5 * (1 - SCALE) - 0.05
    # occupied_points (what RRT*'s swept check and the route read) holds the recent wall too.
    occ = layered.occupied_points()
    nearest = np.linalg.norm(occ - here, axis=1).min()
    assert d <= nearest + 1e-9 and nearest <= d + 0.27 * layered.voxel_size_m  # the field's interpolation slack


@pytest.mark.parametrize("kind", ["tsdf", "occupancy"])
def test_a_wall_seen_at_range_stays_although_near_frames_read_it_too_far(kind):
    # The wall is read right from 2 m and farther, then 2-3x too far as the vehicle closes in:
    # the near frames carve the fused wall away; the layer keeps it where the path window saw it.
    # Near frames read the wall farther each step (it moves with the vehicle, so they never
    # agree on a cell): the window must reach back to two frames seen from beyond the knee.
    fused_only, layered = _make(kind), _make(kind, recent_obstacles_path_m=2.0)
    true_x, est_x = _fly_toward_wall(fused_only, 7.5, near_too_far=True)
    _fly_toward_wall(layered, 7.5, near_too_far=True)
    here = np.array([[est_x, 0.0, EYE_Z]])
    true_clearance = WALL_X_M - true_x  # 0.5 m
    assert fused_only.clearance(here)[0] > true_clearance + 0.1
    # Within a cell and 2 m of drift (7 %) of the truth.
    d = layered.clearance(here)[0]
    assert d <= true_clearance + 2.0 * (1 - SCALE) + 0.05
    assert d >= true_clearance - 2.0 * (1 - SCALE) - 0.05


@pytest.mark.parametrize("kind", ["tsdf", "occupancy"])
def test_clearance_is_the_exact_distance_to_fused_or_recent_cells_and_never_more(kind):
    m = _make(kind, recent_obstacles_path_m=0.4)
    _fly_toward_wall(m, 6.0)
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(4.0, 8.0, 400), rng.uniform(-1.0, 1.0, 400), rng.uniform(0.3, 1.5, 400)])
    d = m.clearance(q)
    occ = m.occupied_points()
    brute = np.minimum(np.sqrt(((q[:, None, :] - occ[None, :, :]) ** 2).sum(-1)).min(axis=1), m.max_clearance_m)
    assert np.all(d <= brute + 1e-9)  # a lower bound of the distance to every cell it reports
    recent = m._recent.cells() * m.voxel_size_m
    assert len(recent)
    to_recent = np.sqrt(((q[:, None, :] - recent[None, :, :]) ** 2).sum(-1)).min(axis=1)
    assert np.all(d <= np.minimum(to_recent, m.max_clearance_m) + 1e-9)
    # and not needlessly low: within a cell of the exact distance (the field's conservative read)
    assert np.all(d >= brute - m.voxel_size_m)


def test_a_cell_seen_by_one_frame_only_stays_out_of_the_layer():
    # A reading at a fixed range ahead (a wall each closer frame reads farther) moves with the vehicle.
    m = _make("occupancy", recent_obstacles_path_m=5.0)
    camera = CAMERA.scaled(192, 144)
    for i in range(6):
        x = 2.0 + 0.25 * i
        m.integrate(DepthImage(wall_depth(camera, camera_pose(0, 0, EYE_Z, 0), 1.5), camera), camera_pose(x, 0, EYE_Z, 0))
    assert m.stats()["recent_obstacle_cells"] == 0
    # The same reading from the same place twice is a surface.
    m.integrate(DepthImage(wall_depth(camera, camera_pose(0, 0, EYE_Z, 0), 1.5), camera), camera_pose(x, 0, EYE_Z, 0))
    assert m.stats()["recent_obstacle_cells"] > 0


def test_the_layer_forgets_frames_older_than_its_window():
    m = _make("occupancy", recent_obstacles_path_m=0.2, recent_obstacles_max_frames=2)
    _fly_toward_wall(m, 6.0)
    assert m.stats()["recent_obstacle_cells"] > 0
    empty = DepthImage(np.zeros((144, 192), np.float32), CAMERA.scaled(192, 144))
    for _ in range(2):
        m.integrate(empty, camera_pose(0, 0, EYE_Z, 0))
    assert m.stats()["recent_obstacle_cells"] == 0


@pytest.mark.parametrize("kind", ["tsdf", "occupancy"])
def test_save_and_load_keep_the_recent_layer(kind, tmp_path):
    m = _make(kind, recent_obstacles_path_m=0.5)
    _, est_x = _fly_toward_wall(m, 7.25)
    q = np.array([[est_x, 0.0, EYE_Z], [est_x - 0.3, 0.2, EYE_Z]])
    back = type(m).load(m.save(tmp_path / "map.npz"))
    np.testing.assert_array_equal(back.clearance(q), m.clearance(q))


def test_off_by_default_and_bad_values_are_refused():
    assert TSDFMap.Params().recent_obstacles_path_m == 0
    with pytest.raises(ValueError, match="recent_obstacles_path_m"):
        TSDFMap.Params(recent_obstacles_path_m=-1)


def test_incremental_counts_match_a_recount_of_the_window():
    from mononav_maps.recent_obstacles import RecentObstacles

    rng = np.random.default_rng(5)
    layer = RecentObstacles(path_m=1.0, max_frames=6, voxel_size_m=0.05, band_cells=(0, 100), range_m=3.0, min_frames=2)
    x = 0.0
    for _ in range(40):
        x += float(rng.choice([0.0, 0.1, 0.3]))  # hovering, flying, a fast leg
        layer.add_keys(rng.integers(0, 300, size=rng.integers(0, 120)), np.array([x, 0.0, 1.0]))
        keys, counts = np.unique(np.concatenate(layer.keys_per_frame), return_counts=True)
        np.testing.assert_array_equal(layer.keys(), keys[counts >= 2])
        assert len(layer.keys_per_frame) <= 6


def test_the_cone_and_the_height_keep_only_the_head_on_obstacle():
    camera = CAMERA.scaled(192, 144)  # 90 x 74 degrees
    depth = DepthImage(wall_depth(camera, camera_pose(0, 0, EYE_Z, 0), 1.5), camera)
    whole = _make("occupancy", recent_obstacles_path_m=2.0)
    cone = _make("occupancy", recent_obstacles_path_m=2.0, recent_obstacles_cone_deg=20.0)
    high = _make("occupancy", recent_obstacles_path_m=2.0, recent_obstacles_min_z_m=1.2)
    for m in (whole, cone, high):
        for _ in range(2):
            m.integrate(depth, camera_pose(0, 0, EYE_Z, 0))
    c_whole, c_cone, c_high = (m._recent.cells() * m.voxel_size_m for m in (whole, cone, high))
    # the wall 1.5 m ahead: a 20-degree cone sees it within 1.5 tan(10 deg) = 0.26 m of the axis
    assert len(c_cone) and np.abs(c_cone[:, 1]).max() <= 0.27 + 0.05 and np.abs(c_cone[:, 2] - EYE_Z).max() <= 0.27 + 0.05
    assert np.abs(c_whole[:, 1]).max() > 1.0
    assert c_high[:, 2].min() >= 1.2 - 1e-9 and c_whole[:, 2].min() < 1.2
    with pytest.raises(ValueError, match="recent_obstacles_cone_deg"):
        TSDFMap.Params(recent_obstacles_cone_deg=0)
