"""Retargeting: rays are kept, lines stay straight, coverage and field of view are honest."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mononav_core.camera import KINECT, FisheyeCamera, PinholeCamera
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.geometry import make_transform, transform_points
from mononav_core.retarget import Retargeter, view_rotation
from mononav_core.types import DepthImage, Frame

DEMO = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "mononav-demo-hallway"
FISHEYE = FisheyeCamera(width=640, height=480, fx=230.0, fy=230.0, cx=320.5, cy=238.0, k1=0.05, k2=-0.01, k3=0.002, k4=0.0)
THREE_VIEWS = (30.0, 0.0, -30.0)


def sample(map_: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a float map at float target pixels."""
    out = cv2.remap(map_, uv[:, 0].astype(np.float32)[None], uv[:, 1].astype(np.float32)[None], cv2.INTER_LINEAR)
    return out[0]


@pytest.mark.parametrize("source", [WOLFWHOOP_WT05, FISHEYE, KINECT.scaled(320, 240)], ids=["radtan", "fisheye", "pinhole-other-size"])
def test_a_point_projects_to_the_same_ray_before_and_after(source):
    r = Retargeter(source, KINECT, THREE_VIEWS)
    rng = np.random.default_rng(4)
    for i, table in enumerate(r.tables):
        # Points in front of view i, in the view frame, then in the physical camera frame.
        uv_view = np.stack([rng.uniform(5, KINECT.width - 6, 400), rng.uniform(5, KINECT.height - 6, 400)], 1)
        depth = rng.uniform(0.5, 8.0, 400)
        p_view = KINECT.unproject(uv_view) * depth[:, None]
        p_camera = transform_points(table.T_camera_view, p_view)
        uv_source = source.project(p_camera)
        inside = r.valid_mask(i)[np.round(uv_view[:, 1]).astype(int), np.round(uv_view[:, 0]).astype(int)]
        inside &= np.isfinite(uv_source).all(1)
        inside &= (uv_source[:, 0] > 1) & (uv_source[:, 0] < source.width - 2)
        inside &= (uv_source[:, 1] > 1) & (uv_source[:, 1] < source.height - 2)
        assert inside.sum() > 100
        looked_up = np.stack([sample(table.map_x, uv_view), sample(table.map_y, uv_view)], 1)
        np.testing.assert_allclose(looked_up[inside], uv_source[inside], atol=0.02)
        # and the view camera sees the same point where the view pixel says
        np.testing.assert_allclose(KINECT.project(p_view), uv_view, atol=1e-6)


def test_remapped_image_carries_source_coordinates():
    src = WOLFWHOOP_WT05
    r = Retargeter(src, KINECT, THREE_VIEWS)
    v, u = np.mgrid[0 : src.height, 0 : src.width].astype(np.float32)
    coords = np.dstack([u, v, np.ones_like(u)])
    for i, table in enumerate(r.tables):
        out = r.remap(coords, i)
        ok = r.valid_mask(i) & (out[..., 2] > 0.999)  # away from the black border blend
        assert ok.mean() > 0.6
        np.testing.assert_allclose(out[..., 0][ok], table.map_x[ok], atol=0.05)
        np.testing.assert_allclose(out[..., 1][ok], table.map_y[ok], atol=0.05)


def test_view_poses_compose_with_the_frame_pose():
    r = Retargeter(WOLFWHOOP_WT05, KINECT, (45.0, 0.0), pitch_deg=10.0)
    T_world_camera = make_transform(view_rotation(12.0), (1.0, 2.0, 0.5))
    frame = Frame(np.zeros((480, 640, 3), np.uint8), WOLFWHOOP_WT05, 1.5, T_world_camera, index=7)
    views = r.views(frame)
    assert [v.view_index for v in views] == [0, 1] and all(v.frame_index == 7 for v in views)
    left = views[0]
    np.testing.assert_allclose(left.T_world_camera, T_world_camera @ left.T_camera_view)
    # the left view's optical axis points left (-x in RDF) and up (-y) in the physical camera
    axis = left.T_camera_view[:3, 2]
    assert axis[0] < -0.6 and axis[1] < -0.1
    np.testing.assert_allclose(np.degrees(np.arctan2(-axis[0], axis[2])), 45.0, atol=1e-9)


# -- straight lines ----------------------------------------------------------------------------

def opencv_rays(camera, uv: np.ndarray) -> np.ndarray:
    """Rays of radial-tangential pixels by OpenCV's own undistortion (an independent check of
    the camera model, and fast)."""
    pts = cv2.undistortPoints(
        uv.reshape(-1, 1, 2).astype(np.float64), camera.K, camera.distortion, None, None, None,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9),
    ).reshape(-1, 2)
    rays = np.column_stack([pts, np.ones(len(pts))])
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def render_checkerboard(camera, centre_camera_m, R_camera_board, square_m=0.1, squares=(9, 7), supersample=1):
    """Ray-cast a checkerboard plane (centred at ``centre_camera_m``, normal along R's z axis)
    through ``camera``. Returns a uint8 gray image and the
    board's inner corners (3D, camera frame)."""
    h, w = camera.shape
    s = supersample
    off = (np.arange(s) + 0.5) / s - 0.5
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    acc = np.zeros((h, w))
    normal = R_camera_board[:, 2]
    origin = np.asarray(centre_camera_m, dtype=np.float64)
    ex, ey = R_camera_board[:, 0], R_camera_board[:, 1]
    cols, rows = squares
    for du in off:
        for dv in off:
            rays = opencv_rays(camera, np.stack([(u + du).ravel(), (v + dv).ravel()], 1))
            t = (origin @ normal) / (rays @ normal)
            p = rays * t[:, None] - origin
            a, b = p @ ex / square_m + cols / 2, p @ ey / square_m + rows / 2
            on = (t > 0) & (a >= 0) & (a < cols) & (b >= 0) & (b < rows)
            # A smooth checker (saddles exactly at the corners) needs no anti-aliasing.
            val = np.where(on, 128 + 100 * np.tanh(3 * np.sin(np.pi * a) * np.sin(np.pi * b)), 128.0)
            acc += val.reshape(h, w)
    img = (acc / (s * s)).astype(np.uint8)
    ia, ib = np.meshgrid(np.arange(1, cols), np.arange(1, rows))
    corners = origin + ((ia.ravel() - cols / 2) * square_m)[:, None] * ex + ((ib.ravel() - rows / 2) * square_m)[:, None] * ey
    return img, corners


def line_residuals(points: np.ndarray) -> float:
    """Largest distance (px) of the points from their total-least-squares line."""
    c = points - points.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return float(np.abs(c @ vt[1]).max())


def grid_straightness(corners_uv: np.ndarray, squares=(9, 7)) -> float:
    cols, rows = squares[0] - 1, squares[1] - 1
    g = corners_uv.reshape(rows, cols, 2)
    return max(max(line_residuals(g[i]) for i in range(rows)), max(line_residuals(g[:, j]) for j in range(cols)))


@pytest.mark.parametrize("yaw_deg", THREE_VIEWS)
def test_checkerboard_through_the_demo_calibration_comes_out_straight(yaw_deg):
    src = WOLFWHOOP_WT05
    r = Retargeter(src, KINECT, THREE_VIEWS)
    i = THREE_VIEWS.index(yaw_deg)
    # A board 1.3 m along view i's axis, tilted so its lines cross the view obliquely.
    R_camera_view = r.tables[i].T_camera_view[:3, :3]
    raw, corners_3d = render_checkerboard(src, R_camera_view[:, 2] * 1.3, R_camera_view @ view_rotation(25.0, 10.0))
    view = r.remap(raw, i)
    found, corners = cv2.findChessboardCornersSB(view, (8, 6), flags=cv2.CALIB_CB_ACCURACY)
    assert found, f"board not found in view {i}"
    corners = corners.reshape(-1, 2)
    expected = KINECT.project(transform_points(np.linalg.inv(r.tables[i].T_camera_view), corners_3d))
    # findChessboardCornersSB may start the grid at either end; match the order to the expectation
    if np.linalg.norm(corners[0] - expected[0]) > np.linalg.norm(corners[-1] - expected[0]):
        corners = corners[::-1]
    assert np.abs(corners - expected).max() < 0.5, "corners are not where the view camera puts them"
    assert grid_straightness(corners) < 0.5, "board lines are not straight in the view"
    # The same board in the raw distorted image is visibly curved (the test can fail).
    found_raw, raw_corners = cv2.findChessboardCornersSB(raw, (8, 6), flags=cv2.CALIB_CB_ACCURACY)
    if found_raw:
        raw_corners = raw_corners.reshape(-1, 2)
        relative_raw = grid_straightness(raw_corners) / np.ptp(raw_corners, axis=0).max()
        relative_view = grid_straightness(corners) / np.ptp(corners, axis=0).max()
        assert relative_raw > 3 * relative_view


def edge_curvatures(gray: np.ndarray, valid: np.ndarray, min_extent_px: float) -> np.ndarray:
    """Sagitta / length of smooth edge chains (Canny, cut at junctions, parabola fit < 1 px)."""
    edges = cv2.Canny(cv2.GaussianBlur(gray, (5, 5), 1.2), 40, 120) > 0
    edges &= cv2.erode(valid.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    neighbours = cv2.filter2D(edges.astype(np.uint8), -1, np.ones((3, 3), np.float32)) - edges
    edges &= ~(neighbours > 2)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(edges.astype(np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_extent_px:
            continue
        ys, xs = np.nonzero(labels == k)
        p = np.stack([xs, ys], 1).astype(float)
        c = p - p.mean(0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        along, perp = c @ vt[0], c @ vt[1]
        extent = float(np.ptp(along))
        if extent < min_extent_px:
            continue
        coef = np.polyfit(along, perp, 2)
        if np.sqrt(np.mean((perp - np.polyval(coef, along)) ** 2)) > 1.0:
            continue  # a corner or texture, not one smooth edge
        out.append(abs(coef[0]) * (extent / 2) ** 2 / extent)
    return np.array(out)


@pytest.mark.shared_data
@pytest.mark.skipif(not DEMO.is_dir(), reason=f"demo dataset not found at {DEMO}")
def test_demo_hallway_edges_are_straight_in_every_view():
    from mononav_core.camera import load_intrinsics_json

    cam = load_intrinsics_json(DEMO / "intrinsics.json", image_dir=DEMO / "crazyflie-rgb-images")
    r = Retargeter(cam, KINECT, THREE_VIEWS)
    files = sorted((DEMO / "crazyflie-rgb-images").glob("*.jpg"))[::10]
    assert len(files) >= 5
    raw_curv, view_curv = [], [[] for _ in THREE_VIEWS]
    for f in files:
        rgb = cv2.imread(str(f))[:, :, ::-1]
        raw_curv.append(edge_curvatures(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), np.ones(cam.shape, bool), 60))
        for i in range(len(THREE_VIEWS)):
            gray = cv2.cvtColor(r.remap(np.ascontiguousarray(rgb), i), cv2.COLOR_RGB2GRAY)
            # views magnify ~2.5x (fx 525 vs 210): ask for edges of about the same angular length
            view_curv[i].append(edge_curvatures(gray, r.valid_mask(i), 120))
    raw = np.concatenate(raw_curv)
    assert len(raw) > 50
    for i, chunks in enumerate(view_curv):
        v = np.concatenate(chunks)
        assert len(v) >= 10, f"view {i}: too few long edges found ({len(v)})"
        # A straight edge has sagitta/length ~ 0; the raw fish-eye edges bend (median ~0.007).
        assert np.median(v) < 0.6 * np.median(raw), f"view {i}: edges not straighter than in the raw frame"
        assert np.percentile(v, 75) < 0.01, f"view {i}: edges bend by more than 1% of their length"


# -- coverage, field of view, resolution, depth ----------------------------------------------------

def test_field_of_view_report_one_and_three_views():
    one = Retargeter(WOLFWHOOP_WT05, KINECT).field_of_view_report()
    three = Retargeter(WOLFWHOOP_WT05, KINECT, THREE_VIEWS).field_of_view_report()
    hfov, _ = KINECT.field_of_view_deg()
    assert one["union_hfov_deg"] == pytest.approx(hfov, abs=0.3)
    assert one["view_coverage"] == [1.0]
    # three views at +-30 deg keep the whole horizontal field of the camera (115.7 deg)
    assert three["union_hfov_deg"] == pytest.approx(three["source_hfov_deg"], abs=0.5)
    assert three["source_pixels_used"] > 2.5 * one["source_pixels_used"]
    # views beyond the camera's field keep nothing and the union does not count them
    far = Retargeter(WOLFWHOOP_WT05, KINECT, (0.0, 95.0)).field_of_view_report()
    assert far["view_coverage"][1] == 0.0 and far["union_hfov_deg"] == pytest.approx(hfov, abs=0.3)


def test_uncovered_pixels_are_masked_in_depth():
    r = Retargeter(WOLFWHOOP_WT05, KINECT, (45.0,))
    mask = r.valid_mask(0)
    assert 0.5 < mask.mean() < 0.9
    depth = r.mask_uncovered(DepthImage(np.full(KINECT.shape, 2.0, np.float32), KINECT), 0)
    assert np.isnan(depth.depth_m[~mask]).all() and (depth.depth_m[mask] == 2.0).all()
    view = r.remap(np.full((480, 640, 3), 255, np.uint8), 0)
    assert (view[~mask] == 0).all()


def test_frames_of_another_size_scale_the_camera_matrix():
    src = WOLFWHOOP_WT05
    r = Retargeter(src, KINECT, (0.0,))
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    full = r.remap(np.dstack([u, v, u]), 0)
    half = cv2.resize(np.dstack([u, v, u]), (320, 240), interpolation=cv2.INTER_LINEAR)
    frame = Frame(np.zeros((240, 320, 3), np.uint8), src, 0.0, np.eye(4))
    assert r.views(frame)[0].image.shape == (480, 640, 3)
    out = r.remap(half, 0)
    # coordinates sampled from the half-size image are the full-size ones (to the resize's blur)
    centre = (slice(100, 380), slice(100, 540))
    assert np.median(np.abs(out[centre][..., 0] - full[centre][..., 0])) < 1.0


def test_bad_frames_are_refused_clearly():
    r = Retargeter(WOLFWHOOP_WT05, KINECT)
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        r.views(Frame(np.zeros((480, 640), np.uint8), WOLFWHOOP_WT05, 0.0, np.eye(4)))
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        r.views(Frame(np.zeros((480, 640, 3), np.float32), WOLFWHOOP_WT05, 0.0, np.eye(4)))
    with pytest.raises(ValueError, match="interpolation"):
        Retargeter(WOLFWHOOP_WT05, KINECT, interpolation="cubic-ish")
    with pytest.raises(ValueError, match="at least one"):
        Retargeter(WOLFWHOOP_WT05, KINECT, ())


def test_remap_depth_remeasures_z_along_the_rotated_axis():
    # A fronto-parallel wall at 3 m in the physical camera, seen by a view turned 30 deg left.
    src = PinholeCamera(640, 480, 300.0, 300.0, 319.5, 239.5)
    r = Retargeter(src, KINECT, (30.0,))
    rays = src.ray_directions()
    z_src = np.full(src.shape, 3.0, np.float32)
    z_view = r.remap_depth(z_src, 0)
    ok = np.isfinite(z_view)
    assert ok.mean() > 0.3
    # exact: view ray d_view hits plane z_cam = 3 at t = 3 / (R d)_z; z_view = t * d_view_z
    R = r.tables[0].T_camera_view[:3, :3]
    d_view = KINECT.ray_directions()
    expected = 3.0 / (d_view @ R.T)[..., 2] * d_view[..., 2]
    np.testing.assert_allclose(z_view[ok], expected[ok], rtol=0.01)
    assert rays.shape == (480, 640, 3)
