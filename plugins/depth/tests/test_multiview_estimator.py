"""The multiview estimator on analytic scenes: textured planes rendered through a pinhole camera."""

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.camera import PinholeCamera
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import make_transform, pose_2d, rotation_x, rotation_y
from mononav_core.interfaces import Context
from mononav_core.types import DepthImage, View
from mononav_depth.multiview import MultiViewParams, MultiViewStereoDepth
from mononav_depth.mvs_synthetic import TexturedPlane, hallway_planes, render

CAM = PinholeCamera(160, 120, 80.0, 80.0, 79.5, 59.5)
PLANE_DEPTH_M = 2.5
PLANE = [TexturedPlane((0, 0, 1), PLANE_DEPTH_M, (1, 0, 0), cell_m=0.06)]
# Camera poses (optical RDF, the plane is the world plane z = 2.5 m in front of them).
T_REF = np.eye(4)
T_LEFT = make_transform(None, (-0.25, 0.0, 0.0))
T_OTHER = make_transform(None, (-0.12, 0.05, -0.1))


def estimator(**params) -> MultiViewStereoDepth:
    params.setdefault("resolution", (CAM.width, CAM.height))
    params.setdefault("min_confirming_sources", 1)  # most tests match against one source
    return MultiViewStereoDepth(MultiViewParams(**params), Context(seed=0))


def view(T, index, planes=PLANE, camera=CAM, **render_kw):
    image, depth = render(camera, T, planes, **render_kw)
    return View(image, camera, T, 0.1 * index, frame_index=index), depth


@pytest.fixture(scope="module")
def plane_views():
    ref, gt = view(T_REF, 2)
    return ref, gt, view(T_LEFT, 0)[0], view(T_OTHER, 1)[0]


def relative_error(depth, gt):
    ok = np.isfinite(depth)
    return ok, np.abs(depth[ok] - gt[ok]) / gt[ok]


def test_textured_plane_from_two_poses_is_recovered_within_5_percent(plane_views):
    ref, gt, left, _ = plane_views
    out = estimator().estimate(ref, [left])
    assert isinstance(out, DepthImage) and out.camera == CAM and out.depth_m.dtype == np.float32
    ok, err = relative_error(out.depth_m, gt)
    assert ok.mean() > 0.6, f"only {ok.mean():.0%} of the pixels have depth"
    assert abs(np.median(out.depth_m[ok]) / PLANE_DEPTH_M - 1) < 0.01
    assert np.mean(err < 0.05) > 0.98, f"{np.mean(err >= 0.05):.1%} of the valid pixels are off by 5% or more"


def test_one_source_gives_no_depth_by_default(plane_views):
    ref, _, left, _ = plane_views
    est = estimator(min_confirming_sources=2)  # the default
    assert MultiViewParams().min_confirming_sources == 2
    assert np.isnan(est.estimate(ref, [left]).depth_m).all()
    # Without the agreement test a single source is used (and then unguarded against pose errors).
    unchecked = estimator(min_confirming_sources=2, require_agreement=False)
    assert np.isfinite(unchecked.estimate(ref, [left]).depth_m).mean() > 0.5


def test_two_sources_agree_on_the_plane(plane_views):
    ref, gt, left, other = plane_views
    est = estimator(min_confirming_sources=2)
    out = est.estimate(ref, [left, other])
    ok, err = relative_error(out.depth_m, gt)
    assert len(est.last_diagnostics["sources"]) == 2
    assert ok.mean() > 0.5
    assert np.mean(err < 0.05) > 0.98


def test_brightness_change_between_views_is_tolerated(plane_views):
    ref, gt, _, _ = plane_views
    darker, _ = view(T_LEFT, 0, brightness_gain=0.7, brightness_offset=0.1)
    ok, err = relative_error(estimator().estimate(ref, [darker]).depth_m, gt)
    assert ok.mean() > 0.6
    assert np.mean(err < 0.05) > 0.98


def test_textureless_region_is_invalid():
    flat = [TexturedPlane((0, 0, 1), PLANE_DEPTH_M, (1, 0, 0), cell_m=0.06, flat_box_uv_m=(-1.0, -0.6, 0.3, 0.6))]
    ref, gt = view(T_REF, 1, flat)
    src, _ = view(T_LEFT, 0, flat)
    depth = estimator().estimate(ref, [src]).depth_m
    # The flat box in pixels: u = cx + f X / Z, v = cy + f Y / Z (texture axes: u along x, v along y).
    u0, u1 = CAM.cx + CAM.fx * np.array([-1.0, 0.3]) / PLANE_DEPTH_M
    v0, v1 = CAM.cy + CAM.fy * np.array([-0.6, 0.6]) / PLANE_DEPTH_M
    # Inset by half the NCC window plus the pre-smoothing reach: those windows see only the flat box.
    inset = MultiViewParams().window_px // 2 + 4
    inner = depth[int(v0) + inset : int(v1) - inset, int(u0) + inset : int(u1) - inset]
    assert inner.size > 300
    assert np.isnan(inner).all(), f"{np.isfinite(inner).sum()} textureless pixels got a depth"
    outside = depth[:, int(u1) + inset :]
    assert np.isfinite(outside).mean() > 0.5, "the textured part should still have depth"


def test_pure_rotation_gives_no_depth(plane_views):
    ref, _, _, _ = plane_views
    turned, _ = view(make_transform(rotation_y(np.radians(3.0))), 0)
    # Default settings skip a source without baseline altogether ...
    est = estimator()
    assert np.isnan(est.estimate(ref, [turned]).depth_m).all()
    assert est.last_diagnostics["sources"] == []
    # ... and with the baseline gate opened, the parallax test refuses (0.5 mm of baseline).
    nearly, _ = view(make_transform(rotation_y(np.radians(3.0)), (0.0005, 0.0, 0.0)), 0)
    est = estimator(min_baseline_m=1e-4)
    assert np.isnan(est.estimate(ref, [nearly]).depth_m).all()
    assert len(est.last_diagnostics["sources"]) == 1


def test_first_frame_is_all_invalid(plane_views):
    ref, _, _, _ = plane_views
    out = estimator().estimate(ref, [])
    assert out.depth_m.shape == CAM.shape and np.isnan(out.depth_m).all()
    assert np.isnan(estimator().estimate(ref).depth_m).all()


def test_results_are_deterministic(plane_views):
    ref, _, left, other = plane_views
    a = estimator(min_confirming_sources=2).estimate(ref, [left, other]).depth_m
    b = estimator(min_confirming_sources=2).estimate(ref, [left, other]).depth_m
    assert np.isfinite(a).mean() > 0.3
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(a[np.isfinite(a)], b[np.isfinite(b)])


@pytest.mark.parametrize(
    "perturbation",
    [make_transform(rotation_y(np.radians(2.0))), make_transform(rotation_x(np.radians(2.0))),
     make_transform(rotation_y(np.radians(4.0))), make_transform(None, (0.06, 0.0, 0.0))],
    ids=["yaw2deg", "pitch2deg", "yaw4deg", "shift6cm"],
)
def test_a_wrong_source_pose_costs_valid_pixels_not_correctness(plane_views, perturbation):
    ref, gt, left, other = plane_views
    est = estimator(min_confirming_sources=2)
    good_ok, _ = relative_error(est.estimate(ref, [left, other]).depth_m, gt)
    wrong = View(other.image, CAM, other.T_world_camera @ perturbation, other.timestamp_s, frame_index=other.frame_index)
    depth = est.estimate(ref, [left, wrong]).depth_m
    ok, err = relative_error(depth, gt)
    assert ok.mean() < 0.5 * good_ok.mean(), f"valid share {ok.mean():.1%} vs {good_ok.mean():.1%} with right poses"
    confidently_wrong = np.sum(err > 0.1) / depth.size
    assert confidently_wrong < 0.01, f"{confidently_wrong:.2%} of the image has depth off by more than 10%"


def test_forward_flight_leaves_the_focus_of_expansion_empty():
    planes = hallway_planes()
    poses = [pose_2d(0.1 * i, 0.0, 1.2, 0.0) @ T_BODY_CAMERA_FORWARD for i in range(5)]
    views = [view(T, i, planes)[0] for i, T in enumerate(poses)]
    ref, gt = view(poses[-1], 4, planes)
    out = estimator(target_baseline_m=0.3, min_confirming_sources=2).estimate(ref, views[:-1])
    centre = out.depth_m[50:70, 70:90]  # around the principal point: the focus of expansion
    assert np.isnan(centre).all(), "no parallax at the focus of expansion: depth there is a guess"
    ok, err = relative_error(out.depth_m, gt)
    assert ok.mean() > 0.3
    assert np.mean(err < 0.1) > 0.95


def test_views_at_another_resolution_are_resampled_and_answered_in_their_camera(plane_views):
    big = CAM.scaled(320, 240)
    ref, gt = view(T_REF, 1, camera=big)
    src, _ = view(T_LEFT, 0, camera=big)
    out = estimator(resolution=(160, 120)).estimate(ref, [src])
    assert out.camera == big and out.depth_m.shape == (240, 320)
    ok, err = relative_error(out.depth_m, gt)
    assert ok.mean() > 0.5 and np.mean(err < 0.05) > 0.97


def test_input_camera_and_history_come_from_params():
    est = MultiViewStereoDepth(MultiViewParams(input_camera={"width": 320, "height": 240, "fx": 200.0}, history_frames=5))
    assert est.input_camera == PinholeCamera(320, 240, 200.0, 200.0, 159.5, 119.5)
    assert est.history_frames == 5
    assert MultiViewStereoDepth().input_camera is None


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"min_depth_m": 5.0, "max_depth_m": 2.0}, "min_depth_m"),
        ({"window_px": 6}, "odd"),
        ({"hypotheses": 2}, "greater than or equal"),
        ({"resolution": (8, 8)}, "resolution"),
        ({"min_baseline_m": 2.0}, "min_baseline_m"),
        ({"source_views": 1}, "min_confirming_sources"),
        ({"no_such_key": 1}, "Extra inputs"),
    ],
)
def test_bad_params_are_refused_with_a_clear_message(bad, message):
    with pytest.raises(ValidationError, match=message):
        MultiViewParams(**bad)


def test_wrong_images_are_refused(plane_views):
    ref, _, left, _ = plane_views
    bad = View(ref.image[:, :, 0], CAM, ref.T_world_camera, 0.0, frame_index=2)
    with pytest.raises(ValueError, match="shape"):
        estimator().estimate(bad, [left])
    with pytest.raises(ValueError, match="shape"):
        estimator().estimate(bad, [])  # refused on the first frame too, not silently all-NaN
    as_float = View(ref.image.astype(np.float32), CAM, ref.T_world_camera, 0.0, frame_index=2)
    with pytest.raises(ValueError, match="uint8"):
        estimator().estimate(as_float, [left])
