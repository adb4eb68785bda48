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
    carves_free_space = True  # through the seen-space grid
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


# -- observed space (seen_space.py) ------------------------------------------------------------------
def _at(x, y=0.0, z=EYE_Z):
    return np.array([[x, y, z]])


def test_known_covers_the_observed_free_space_in_front_of_a_surface():
    m, surfaces_only = small(), small(seen_voxel_m=None)
    for target in (m, surfaces_only):
        _wall(target, 3.0, 4)
    v = m.voxel_size_m
    # 1 m and 2 m in front of the wall lie far outside the truncation band (8 voxels, 0.375 m).
    assert not surfaces_only.known(np.concatenate([_at(1.0), _at(2.0)])).any()
    assert m.known(np.concatenate([_at(0.2), _at(1.0), _at(2.0), _at(2.0, 0.8), _at(2.9)])).all()
    # Unseen: behind the wall (past the truncation band), beside and behind the camera.
    assert not m.known(np.concatenate([_at(3.0 + 10 * v), _at(0.5, 1.5), _at(-0.5), _at(1.0, 0.0, 2.4)])).any()
    # Obstacles and clearance are those of the TSDF alone.
    np.testing.assert_array_equal(m.occupied_points(), surfaces_only.occupied_points())
    probes = np.concatenate([_at(x, y) for x in (0.5, 1.5, 2.5) for y in (-0.5, 0.0, 0.5)])
    np.testing.assert_array_equal(m.clearance(probes), surfaces_only.clearance(probes))
    assert m.stats()["seen_cells"] > 0 and surfaces_only.stats()["seen_cells"] == 0


def test_seen_cells_follow_the_frustum_edge():
    # The 90 degree camera: a point at 45 degrees minus a cell is seen, plus a cell it is not.
    m = small(seen_voxel_m=0.05)
    _wall(m, 3.0, 1)
    assert m.known(_at(2.0, 2.0 - 0.15))[0]
    assert not m.known(_at(2.0, 2.0 + 0.15))[0]


def test_depth_beyond_range_clears_up_to_depth_max():
    far = DepthImage(np.full(CAMERA.shape, 20.0, dtype=np.float32), CAMERA)  # open space, 20 m
    m, strict = small(), small(clear_beyond_depth_max=False)
    T = camera_pose(0, 0, EYE_Z, 0)
    for target in (m, strict):
        target.integrate(far, T)
    assert m.known(np.concatenate([_at(1.0), _at(6.5)])).all()
    assert not m.known(_at(7.5))[0]  # past depth_max_m (7 m)
    assert not strict.known(_at(1.0))[0]
    assert m.occupied_points().shape == (0, 3) and m.stats()["active_blocks"] == 0  # no surface from it
    # Infinite depth is not a measurement.
    inf = small()
    inf.integrate(DepthImage(np.full(CAMERA.shape, np.inf, dtype=np.float32), CAMERA), T)
    assert not inf.known(_at(1.0))[0]


def test_sliding_window_forgets_seen_space():
    m = small(window_frames=1)
    _wall(m, 2.0, 1)
    assert m.known(_at(1.0))[0]
    _wall(m, 2.0, 1, camera_pose(0, 0, EYE_Z, np.pi))  # looking the other way; the first frame leaves
    assert not m.known(_at(1.0))[0] and m.known(_at(-1.0))[0]


def test_seen_space_survives_save_and_load(tmp_path):
    m = small(window_frames=3)
    m.integrate(DepthImage(np.full(CAMERA.shape, 20.0, dtype=np.float32), CAMERA), camera_pose(0, 0, EYE_Z, 0))
    loaded = TSDFMap.load(m.save(tmp_path / "m.npz"))
    probes = np.concatenate([_at(x, y) for x in (1.0, 4.0, 6.5, 7.5) for y in (-1.0, 0.0, 1.0)])
    np.testing.assert_array_equal(loaded.known(probes), m.known(probes))
    assert loaded.known(_at(6.5))[0]
    # The window keeps the beyond-range mask: a rebuild after load gives the same seen space.
    for target in (m, loaded):
        _wall(target, 2.0, 3, camera_pose(0, 0, EYE_Z, np.pi / 2))
    np.testing.assert_array_equal(loaded.known(probes), m.known(probes))
    assert not loaded.known(_at(6.5))[0]  # the open-space frame left the window


def test_seen_voxel_is_validated():
    with pytest.raises(ValueError, match="seen_voxel_m"):
        TSDFMap.Params(seen_voxel_m=0.0)


def test_a_frame_whose_few_valid_pixels_touch_no_block_is_integrated_as_empty():
    # Open3D samples pixels with a stride when it looks for touched blocks: four valid pixels
    # between its samples (a sparse multiview estimate) touch none, and Open3D raises. Found in a
    # multiview benchmark episode that ended as an error row; now the frame counts and adds nothing.
    m = small()
    d = np.zeros((CAMERA.height, CAMERA.width), np.float32)
    d[30:32, 40:42] = 2.0
    m.integrate(DepthImage(d, CAMERA), camera_pose(0, 0, EYE_Z, 0))
    assert m.stats()["frames_integrated"] == 1 and m.stats()["occupied_cells"] == 0
    _wall(m, 2.0, 4)  # the map goes on as usual
    assert m.stats()["occupied_cells"] > 0
