"""Carving of contradicted obstacles (mononav_maps.carving, tsdf ``carve_contradicted``): a
phantom wall that the truncation band never reaches again is cleared, while readings the depth
error allows (the near-field law, the scale error) and thin obstacles in front of far ones are
kept."""

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, EYE_Z, camera_pose, wall_depth
from mononav_core.types import DepthImage
from mononav_maps.carving import ReadingEnvelope, min_pyramid
from mononav_maps.tsdf import TSDFMap

CAM = CAMERA.scaled(192, 144)
SIGMA = 0.172  # the oracle profile's log depth error, all terms (docs/perception.md)


def _tsdf(carve: bool) -> TSDFMap:
    return TSDFMap(TSDFMap.Params(block_count=1500, carve_contradicted=carve))


def _look(m, x: float, depth: np.ndarray) -> None:
    m.integrate(DepthImage(depth.astype(np.float32), CAM), camera_pose(x, 0.0, EYE_Z, 0.0))


def _occupied_between(m, x0: float, x1: float) -> int:
    """Occupied cells with x in [x0, x1] inside the view of every later frame (|y| <= 0.8 m,
    within 0.5 m of the eye's height)."""
    occ = m.occupied_points()
    inside = (occ[:, 0] >= x0) & (occ[:, 0] <= x1) & (np.abs(occ[:, 1]) <= 0.8) & (np.abs(occ[:, 2] - EYE_Z) <= 0.5)
    return int(inside.sum())


def _phantom_then_truth(m) -> None:
    """A wall fused at x = 4 m from far back (a bad far reading), then the real one at 8.5 m seen
    from 2-3 m: every later ray through the phantom ends 4 m behind it, outside the band."""
    for x in np.arange(0.0, 0.51, 0.1):
        _look(m, x, wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 4.0))
    for x in np.arange(2.0, 3.01, 0.125):
        _look(m, x, wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 8.5))


def test_a_phantom_wall_the_band_never_reaches_again_is_carved():
    kept, carved = _tsdf(False), _tsdf(True)
    _phantom_then_truth(kept)
    _phantom_then_truth(carved)
    assert _occupied_between(kept, 3.5, 4.5) > 100, "without carving the phantom should persist"
    assert _occupied_between(carved, 3.5, 4.5) == 0
    assert carved.stats()["carved_votes"] > 0 and kept.stats()["carved_votes"] == 0
    # The real wall stays.
    assert _occupied_between(carved, 8.3, 8.9) == _occupied_between(kept, 8.3, 8.9) > 100
    here = np.array([[3.5, 0.0, EYE_Z]])
    assert kept.clearance(here)[0] <= 0.55 and carved.clearance(here)[0] == carved.max_clearance_m


@pytest.mark.parametrize("scale", [1.0, float(np.exp(2 * SIGMA)), float(np.exp(-2 * SIGMA))])
def test_readings_the_depth_error_allows_carve_nothing(scale):
    """A wall at 4 m approached to 1 m, read with the near-field law and a persistent scale error
    of up to two sigma: carving changes no cell (the band's own update does what it does)."""
    def fly(m):
        for x in np.arange(0.0, 3.01, 0.125):
            g = wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 4.0)
            k, c = 2.01, 0.353
            read = np.where(g < k, k * (g / k) ** c, g) * scale
            _look(m, x, read)
    kept, carved = _tsdf(False), _tsdf(True)
    fly(kept)
    fly(carved)
    assert carved.stats()["carved_votes"] == 0
    a, b = carved.occupied_points(), kept.occupied_points()
    np.testing.assert_array_equal(a[np.lexsort(a.T)], b[np.lexsort(b.T)])


def _post_in_front_of_wall(x: float) -> np.ndarray:
    """A 0.2 m wide plate at x = 3 m (|y| <= 0.1) in front of a wall at 6.5 m."""
    T = camera_pose(x, 0, EYE_Z, 0)
    rays = CAM.ray_directions() @ T[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t_post = (3.0 - x) / rays[..., 0]
    y_hit = t_post * rays[..., 1]
    depth = wall_depth(CAM, T, 6.5)
    on_post = np.abs(y_hit) <= 0.1
    return np.where(on_post, t_post * CAM.ray_directions()[..., 2], depth)


def test_a_thin_post_in_front_of_a_far_wall_is_kept():
    kept, carved = _tsdf(False), _tsdf(True)
    for m in (kept, carved):
        for x in np.arange(0.0, 1.51, 0.125):
            _look(m, x, _post_in_front_of_wall(x))
    post_kept, post_carved = _occupied_between(kept, 2.8, 3.2), _occupied_between(carved, 2.8, 3.2)
    # The wall's readings around the plate contradict nothing the plate's own pixels cover.
    assert post_carved == post_kept > 100
    probe = np.array([[2.5, 0.0, EYE_Z]])
    assert carved.clearance(probe)[0] <= kept.clearance(probe)[0] + 1e-9


def test_one_contradicting_frame_is_one_vote_not_a_verdict():
    """A wall seen in 12 frames survives one frame that reads it 5x too far (the profile's outlier
    blob); a run of such frames clears it, as the TSDF's weighted average would."""
    m = _tsdf(True)
    for x in np.arange(0.0, 0.56, 0.05):
        _look(m, x, wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 3.0))
    before = _occupied_between(m, 2.7, 3.3)
    assert before > 100
    x = 1.0
    blob = np.minimum(5.0 * wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 3.0), 6.9)
    _look(m, x, blob)
    assert _occupied_between(m, 2.7, 3.3) >= 0.9 * before
    for _ in range(30):
        _look(m, x, blob)
    assert _occupied_between(m, 2.7, 3.3) < 0.1 * before


def test_envelope_bounds_the_profile_and_is_off_by_default():
    env = ReadingEnvelope()
    z = np.linspace(0.05, 9.0, 400)
    k, c = 2.01, 0.353
    near_law = np.where(z < k, np.minimum(k * (z / k) ** c, 3.41 * z), z)  # oracle.py's law (cap 3.41x)
    assert np.all(env.largest_reading_m(z) >= near_law * np.exp(3 * SIGMA) * 0.999)
    assert np.all(np.diff(env.largest_reading_m(z)) > 0)  # monotonic: the farthest corner bounds a cell
    # The range a reading can reach (the box carving looks in) inverts the bound.
    for d in (0.8, 1.5, 3.0, 6.9):
        r = env.contradiction_range_m(d)
        assert r == 0.0 if d <= env.margin_m + 1e-9 else abs(env.largest_reading_m(np.array([r]))[0] - d) < 1e-9
    assert env.contradiction_range_m(0.4) == 0.0  # within the drift margin: contradicts nothing
    assert TSDFMap.Params().carve_contradicted is False
    for bad in ({"carve_scale_margin": 0.9}, {"carve_margin_m": -0.1}, {"carve_exponent": 1.5}):
        with pytest.raises(ValueError):
            TSDFMap.Params(**bad)


def test_min_pyramid_levels_are_block_minima():
    image = np.random.default_rng(0).uniform(0.1, 7.0, (48, 70)).astype(np.float32)  # 70: odd at level 1
    levels = min_pyramid(image, 3)
    for k in range(1, 4):
        s = 2 ** k
        padded = np.zeros((-(-48 // s) * s, -(-70 // s) * s), np.float32)  # pad with 0: contradicts nothing
        padded[:48, :70] = image
        ref = padded.reshape(padded.shape[0] // s, s, padded.shape[1] // s, s).min(axis=(1, 3))
        np.testing.assert_array_equal(levels[k], ref)


def test_carving_survives_the_sliding_window_rebuild():
    """With window_frames the grid is rebuilt from the retained frames when one leaves: 14 of the
    15 frames remain (5 of the phantom's), and the rebuild carves the phantom again."""
    kept, carved = (TSDFMap(TSDFMap.Params(block_count=1500, carve_contradicted=c, window_frames=14)) for c in (False, True))
    for m in (kept, carved):
        _phantom_then_truth(m)
    assert _occupied_between(kept, 3.5, 4.5) > 100
    assert _occupied_between(carved, 3.5, 4.5) == 0
    assert _occupied_between(carved, 8.3, 8.9) > 100


def test_a_failed_open3d_write_is_an_error_and_leaves_no_file(tmp_path, monkeypatch):
    """Open3D returns False on a failed write (a full disk) instead of raising: the mesh and
    surface exports must say so and leave nothing under the real name (24 N5)."""
    m = _tsdf(False)
    for x in np.arange(0.0, 0.51, 0.1):
        _look(m, x, wall_depth(CAM, camera_pose(x, 0, EYE_Z, 0), 2.0))
    assert {p.name for p in m.export_ply(tmp_path / "ok")} >= {"map_surface.ply", "map_mesh.ply"}
    monkeypatch.setattr(m._o3d.t.io, "write_triangle_mesh", lambda path, mesh: False)
    with pytest.raises(OSError, match="Open3D could not write.*map_mesh.ply"):
        m.export_ply(tmp_path / "full")
    assert sorted(p.name for p in (tmp_path / "full").iterdir()) == ["map_occupied.ply", "map_surface.ply"]
