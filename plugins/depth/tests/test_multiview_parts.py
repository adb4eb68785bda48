"""Unit tests of the multi-view stereo building blocks: homographies, visibility, winner, sources."""

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import invert, make_transform, pose_2d, rotation_y
from mononav_core.types import View
from mononav_depth.mvs_cost import inverse_depth_hypotheses, plane_sweep_homographies
from mononav_depth.mvs_sources import choose_sources
from mononav_depth.mvs_validity import (
    parallax_gain_and_visibility,
    source_projection_terms,
    visible_hypothesis_range,
    winner,
)

CAM = PinholeCamera(80, 60, 50.0, 52.0, 39.5, 29.5)
T_SRC_REF = make_transform(rotation_y(0.05), (0.12, -0.03, -0.2))


def test_hypotheses_are_uniform_in_inverse_depth():
    d = inverse_depth_hypotheses(0.3, 7.0, 11)
    assert d[0] == pytest.approx(0.3) and d[-1] == pytest.approx(7.0)
    assert np.allclose(np.diff(1.0 / d), (1 / 7.0 - 1 / 0.3) / 10)


def test_plane_homography_maps_points_of_the_plane():
    depths = np.array([0.5, 2.0, 6.0])
    H = plane_sweep_homographies(CAM, CAM, T_SRC_REF, depths)
    uv = np.array([[3.0, 7.0], [40.0, 30.0], [75.0, 55.0]])
    for k, d in enumerate(depths):
        rays = CAM.unproject(uv)
        points_ref = rays * (d / rays[:, 2:3])  # on the plane Z = d
        points_src = points_ref @ T_SRC_REF[:3, :3].T + T_SRC_REF[:3, 3]
        expected = CAM.project(points_src)
        mapped = np.c_[uv, np.ones(3)] @ H[k].T
        assert np.allclose(mapped[:, :2] / mapped[:, 2:], expected, atol=1e-9)


def test_visible_range_matches_a_brute_force_projection():
    inv = 1.0 / inverse_depth_hypotheses(0.3, 7.0, 40)
    a, b = source_projection_terms(CAM, CAM, T_SRC_REF)
    margin = 3
    first, last = visible_hypothesis_range(a, b, inv, CAM, margin)
    for k, w in enumerate(inv):
        p = a + b * w  # proportional to the source point at depth 1/w
        u, v = p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]
        seen = (p[..., 2] > 0) & (u >= margin - 0.5) & (u <= CAM.width - 0.5 - margin)
        seen &= (v >= margin - 0.5) & (v <= CAM.height - 0.5 - margin)
        claimed = (first <= k) & (k <= last)
        assert np.array_equal(seen, claimed), f"hypothesis {k}"


def test_parallax_gain_vanishes_without_translation_and_grows_with_baseline():
    depth = np.full(CAM.shape, 2.0)
    rot_only = make_transform(rotation_y(0.05))
    a, b = source_projection_terms(CAM, CAM, rot_only)
    gain, _ = parallax_gain_and_visibility(a, b, depth, CAM, 0)
    assert np.all(gain < 1e-9)
    lateral = make_transform(None, (0.2, 0.0, 0.0))
    a, b = source_projection_terms(CAM, CAM, lateral)
    gain, seen = parallax_gain_and_visibility(a, b, depth, CAM, 0)
    # Lateral stereo: disparity f b / z, and z d(disparity)/dz has the same magnitude.
    assert np.allclose(gain[seen], CAM.fx * 0.2 / 2.0)


def test_winner_refines_between_hypotheses_and_finds_the_second_minimum():
    inv = np.linspace(3.0, 0.2, 29)
    true_inv = inv[10] + 0.3 * (inv[11] - inv[10])
    x = (inv - true_inv)[:, None, None] * np.ones((1, 2, 3))
    cost = (x * x).astype(np.float32) + 0.1
    cost[20] = 0.2  # a second, worse local minimum
    result = winner(cost, inv)
    assert np.all(result.index == 10)
    assert np.allclose(result.inverse_depth, true_inv, atol=1e-3)
    assert np.allclose(result.second_cost, 0.2)
    assert result.interior.all()


def test_winner_at_range_end_or_beside_unmeasured_is_not_interior():
    inv = np.linspace(3.0, 0.2, 20)
    cost = np.linspace(1.0, 0.1, 20, dtype=np.float32)[:, None, None] * np.ones((1, 1, 2), np.float32)
    cost[15:, 0, 1] = np.inf  # pixel 1: the curve is cut off while still descending
    result = winner(cost, inv)
    assert not result.interior.any()


def _view(x_m, yaw_rad=0.0, index=0):
    T = pose_2d(x_m, 0.0, 1.0, yaw_rad) @ T_BODY_CAMERA_FORWARD
    return View(np.zeros((60, 80, 3), np.uint8), CAM, T, 0.1 * index, frame_index=index)


def test_sources_are_chosen_by_baseline_and_angle():
    ref = _view(1.0, index=9)
    history = [_view(1.0 - 0.1 * (9 - i), index=i) for i in range(9)]
    history[5] = _view(0.6, yaw_rad=np.radians(40), index=5)  # turned too far
    chosen = choose_sources(ref, history, 2, 0.05, 1.0, 0.3, 25.0)
    assert [c.view.frame_index for c in chosen] == [6, 7]  # 0.3 m, then 0.2 m (0.4 m is frame 5)
    assert chosen[0].baseline_m == pytest.approx(0.3)
    assert np.allclose(chosen[0].T_source_reference, invert(history[6].T_world_camera) @ ref.T_world_camera)
    assert choose_sources(ref, [_view(1.0, index=0)], 2, 0.05, 1.0, 0.3, 25.0) == []


def test_sources_with_broken_poses_are_skipped():
    ref = _view(1.0, index=2)
    bad = _view(0.7, index=0)
    T = bad.T_world_camera.copy()
    T[0, 0] = np.nan
    broken = View(bad.image, CAM, T, 0.0, frame_index=0)
    chosen = choose_sources(ref, [broken, _view(0.7, index=1)], 2, 0.05, 1.0, 0.3, 25.0)
    assert [c.view.frame_index for c in chosen] == [1]


def test_small_regions_of_kept_depth_are_dropped_and_large_surfaces_kept():
    from mononav_depth.mvs_validity import remove_small_regions

    depth = np.full((60, 80), 3.0, dtype=np.float32)  # a wall at 3 m ...
    depth[:, :10] = np.nan  # ... with a hole
    depth[20:25, 30:35] = 0.4  # a 25-pixel island of a wrong near match on it
    depth[40:50, 50:70] = np.linspace(2.0, 2.2, 20, dtype=np.float32)  # a 200-pixel box face, smoothly varying
    kept = remove_small_regions(depth, max_region_px=100, max_step_inv_m=0.15)
    assert np.isnan(kept[20:25, 30:35]).all()  # the island is gone
    assert np.array_equal(kept[40:50, 50:70], depth[40:50, 50:70])  # the face is kept as it was
    wall = np.ones(depth.shape, dtype=bool)
    wall[:, :10] = False
    wall[20:25, 30:35] = wall[40:50, 50:70] = False
    assert np.array_equal(kept[wall], depth[wall]) and np.isnan(kept[:, :10]).all()
    assert np.array_equal(remove_small_regions(depth, 0, 0.15), depth, equal_nan=True)  # 0: off
    # The island survives once it is larger than the bound.
    assert np.isfinite(remove_small_regions(depth, 20, 0.15)[20:25, 30:35]).all()
