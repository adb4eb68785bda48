"""The tsdf backend through the maps contract suite, plus its Open3D specifics."""

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, EYE_Z, MapBackendContract, camera_pose, wall_depth
from mononav_core.types import DepthImage
from mononav_maps.occupancy import MapFullError
from mononav_maps.tsdf import TSDFMap


def small(**params):
    params.setdefault("block_count", 600)
    return TSDFMap(TSDFMap.Params(**params))


class TestTSDFContract(MapBackendContract):
    frames_for_confidence = 4  # weight must exceed 3.0 strictly
    # Open3D reads the depth at the nearest pixel: with 96 px images, oblique walls leave holes
    # in the first voxel layer behind the surface, so the room is rendered finer.
    camera = CAMERA.scaled(192, 144)
    # Obstacles are voxels with tsdf < 0: the first lies up to one voxel behind the surface, and
    # a voxel only millimetres behind it can average to tsdf >= 0 (nearest-pixel depth lookup),
    # which puts the obstacle layer up to ~1.1 voxel behind the wall.
    clearance_tolerance_voxels = 1.2
    carves_free_space = False
    supports_unknown_occupied = False

    @pytest.fixture
    def map_factory(self):
        return small


def _wall(m, x_m, times, T=None):
    """A wall ``x_m`` ahead of the camera at pose T (default: at the origin looking along x)."""
    T = camera_pose(0, 0, EYE_Z, 0) if T is None else T
    depth = DepthImage(wall_depth(CAMERA, camera_pose(0, 0, EYE_Z, 0), x_m), CAMERA)
    for _ in range(times):
        m.integrate(depth, T)


def test_original_defaults():
    p = TSDFMap.Params()
    assert p.voxel_size_m == 3.0 / 64.0 and p.trunc_voxels == 8.0 and p.depth_max_m == 7.0
    assert p.weight_threshold == 3.0 and p.device == "CPU:0" and p.block_resolution == 16
    assert p.max_clearance_m >= 1.0


def test_weight_threshold_is_strict():
    m = small()
    _wall(m, 2.0, 3)
    assert m.stats()["occupied_cells"] == 0  # weight 3.0 is not > 3.0
    _wall(m, 2.0, 1)
    assert m.stats()["occupied_cells"] > 0


def test_preallocated_memory_is_reported():
    m = small(block_count=100)
    s = m.stats()
    assert s["preallocated_bytes"] == 100 * 16**3 * (4 + 4 + 12)
    assert s["bytes"] >= s["preallocated_bytes"]
    assert small(block_count=100, color=False).stats()["preallocated_bytes"] == 100 * 16**3 * 8


def test_block_limit_error_leaves_map_unchanged():
    m = small(block_count=40, on_full="error")
    _wall(m, 1.0, 1)
    before = m.stats()
    with pytest.raises(MapFullError, match="block_count"):
        _wall(m, 2.0, 1, camera_pose(0, 0, EYE_Z, np.pi / 2))
    assert m.stats() == before


def test_block_limit_evicts_least_recent():
    m = small(block_count=40, on_full="evict")
    for k in range(4):
        _wall(m, 1.0, 4, camera_pose(0, 0, EYE_Z, k * np.pi / 2))
        assert m.stats()["active_blocks"] <= 40
    # The newest wall (1 m along -y) is present; evicted blocks left no stale voxels behind.
    assert m.clearance(np.array([[0.0, -0.5, EYE_Z]]))[0] == pytest.approx(0.5, abs=m.voxel_size_m)


def test_unknown_occupied_refused_with_reason():
    with pytest.raises(ValueError, match="occupancy"):
        TSDFMap.Params(unknown="occupied")


def test_cuda_request_is_validated():
    with pytest.raises(ValueError, match="CPU:0"):
        TSDFMap.Params(device="GPU")
    from mononav_core.open3d_loader import import_open3d

    if not import_open3d().core.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA"):
            small(device="CUDA:0")


def test_colour_is_fused_into_the_mesh(tmp_path):
    m = small()
    T = camera_pose(0, 0, EYE_Z, 0)
    red = np.zeros(CAMERA.shape + (3,), np.uint8)
    red[..., 0] = 255
    for _ in range(4):
        m.integrate(DepthImage(wall_depth(CAMERA, T, 2.0), CAMERA), T, red)
    files = {f.name: f for f in m.export_ply(tmp_path, "w")}
    assert {"w_occupied.ply", "w_surface.ply", "w_mesh.ply"} <= set(files)
    from mononav_core.open3d_loader import import_open3d

    pcd = import_open3d().t.io.read_point_cloud(str(files["w_surface.ply"]))
    colors = pcd.point.colors.numpy()
    assert len(colors) and colors[:, 0].mean() > 0.9 * colors.max() and colors[:, 1].max() < 0.1 * colors.max()
