"""The occupancy backend through the maps contract suite, plus its own features."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mononav_core.testing.maps import CAMERA, EYE_Z, MapBackendContract, camera_pose, wall_depth
from mononav_core.types import DepthImage
from mononav_maps.occupancy import MapFullError, OccupancyMap


class TestOccupancyContract(MapBackendContract):
    frames_for_confidence = 1
    carves_free_space = True
    supports_unknown_occupied = True

    @pytest.fixture
    def map_factory(self):
        def build(**params):
            params.setdefault("ray_stride_px", 2)
            return OccupancyMap(OccupancyMap.Params(**params))
        return build


def test_from_occupied_points_matches_exact_distance():
    rng = np.random.default_rng(3)
    pts = rng.uniform([0, 0, 0.3], [4, 4, 1.8], size=(300, 3))
    m = OccupancyMap.from_occupied_points(pts)
    v = m.voxel_size_m
    cells = np.unique(np.floor(pts / v + 0.5), axis=0) * v
    q = rng.uniform([0, 0, 0.5], [4, 4, 1.5], size=(400, 3))
    exact = np.minimum(cKDTree(cells).query(q)[0], m.max_clearance_m)
    np.testing.assert_allclose(m.clearance(q), exact, atol=v)
    assert m.stats()["occupied_cells"] == len(cells)


def test_from_occupied_points_known_box_for_unknown_occupied():
    m = OccupancyMap.from_occupied_points(np.array([[1.0, 0.0, 1.0]]), OccupancyMap.Params(unknown="occupied"),
                                          known_box=([-1, -1, 0], [2, 1, 2]))
    q = np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [1.0, 0.9, 1.0]])
    d = m.clearance(q)
    assert d[0] == pytest.approx(1.0, abs=0.05) and d[1] == 0.0
    assert d[2] == pytest.approx(0.15, abs=0.01)  # cells past the box edge (y > 1.025) are unknown


def test_unseen_behind_wall_has_probability_half_and_wall_is_likely():
    m = OccupancyMap(OccupancyMap.Params(ray_stride_px=2))
    T = camera_pose(0, 0, EYE_Z, 0)
    m.integrate(DepthImage(wall_depth(CAMERA, T, 2.0), CAMERA), T)
    p = m.probability(np.array([[3.0, 0, EYE_Z], [2.0, 0, EYE_Z], [1.0, 0, EYE_Z]]))
    assert p[0] == pytest.approx(0.5) and p[1] > 0.6 and p[2] < 0.45


def test_block_limit_error_leaves_map_unchanged():
    m = OccupancyMap(OccupancyMap.Params(max_blocks=20, on_full="error", ray_stride_px=4))
    T = camera_pose(0, 0, EYE_Z, 0)
    with pytest.raises(MapFullError, match="max_blocks"):
        m.integrate(DepthImage(wall_depth(CAMERA, T, 3.0), CAMERA), T)
    assert m.stats()["blocks"] == 0 and m.stats()["frames_integrated"] == 0


def test_block_limit_evicts_oldest():
    m = OccupancyMap(OccupancyMap.Params(max_blocks=400, on_full="evict", ray_stride_px=2))
    for k in range(4):
        T = camera_pose(0, 0, EYE_Z, k * np.pi / 2)
        m.integrate(DepthImage(wall_depth(CAMERA, camera_pose(0, 0, EYE_Z, 0), 2.0), CAMERA), T)
        assert m.stats()["blocks"] <= 400
    # The newest view (yaw 270 deg, looking to -y) is still in the map.
    assert m.known(np.array([[0.0, -1.0, EYE_Z]]))[0]


def test_window_with_eviction_stays_consistent():
    m = OccupancyMap(OccupancyMap.Params(max_blocks=400, window_frames=2, ray_stride_px=2))
    for k in range(6):
        T = camera_pose(0, 0, EYE_Z, k * np.pi / 2)
        m.integrate(DepthImage(wall_depth(CAMERA, camera_pose(0, 0, EYE_Z, 0), 2.0), CAMERA), T)
    counts = m._store.pool["count"]
    assert counts.min() >= 0 and counts.max() <= 2


def test_bad_params_have_clear_messages():
    with pytest.raises(ValueError, match="obstacle_min_z_m"):
        OccupancyMap.Params(obstacle_min_z_m=2.0, obstacle_max_z_m=1.0)
    with pytest.raises(ValueError, match="window_frames"):
        OccupancyMap.Params(window_frames=0)
    with pytest.raises(ValueError, match="extra|permitted"):
        OccupancyMap.Params(voxel=0.1)
