"""``mononav calibrate`` on chessboard images rendered through known cameras."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mononav_core.camera import KINECT, FisheyeCamera, RadTanCamera, load_intrinsics_json
from mononav_core.cli import main
from mononav_core.commands.calibrate import calibrate_images, check_against_target, detect_corners
from mononav_core.errors import InputError
from mononav_core.geometry import make_transform, rotation_x, rotation_y, rotation_z

COLS, ROWS, SQUARE_M = 9, 6, 0.03
SUPERSAMPLE = 2  # box-filtered 2x2 supersampling: anti-aliased edges keep corners sub-pixel accurate
RADTAN = RadTanCamera(640, 480, 300.0, 302.0, 322.0, 236.0, k1=-0.28, k2=0.09, p1=0.001, p2=-0.0005, k3=-0.01)
FISHEYE = FisheyeCamera(640, 480, 190.0, 190.0, 320.0, 240.0, k1=0.03, k2=-0.01, k3=0.002, k4=0.0)


def board_poses(n, seed=0):
    """T_camera_board of ``n`` varied board placements 0.35-0.6 m in front of the camera."""
    rng = np.random.default_rng(seed)
    centre = np.array([(COLS - 1) / 2 * SQUARE_M, (ROWS - 1) / 2 * SQUARE_M, 0.0])
    poses = []
    for _ in range(n):
        R = rotation_x(rng.uniform(-0.5, 0.5)) @ rotation_y(rng.uniform(-0.5, 0.5)) @ rotation_z(rng.uniform(-0.3, 0.3))
        offset = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.13, 0.13), rng.uniform(0.35, 0.6)])
        poses.append(make_transform(R, offset - R @ centre))
    return poses


def render_board(camera, T_camera_board):
    """Ray-trace a chessboard (white margin, grey background) through ``camera``.

    Only pixels inside the board's projected bounding box are traced (the rest is background).
    """
    hi = camera.scaled(camera.width * SUPERSAMPLE, camera.height * SUPERSAMPLE)
    R, t = T_camera_board[:3, :3], T_camera_board[:3, 3]
    outline = [(x, y) for x in np.linspace(-2, COLS + 1, 25) for y in (-2, ROWS + 1)]
    outline += [(x, y) for y in np.linspace(-2, ROWS + 1, 25) for x in (-2, COLS + 1)]
    corners = np.array([[x * SQUARE_M, y * SQUARE_M, 0.0] for x, y in outline]) @ R.T + t
    uv = hi.project(corners)
    assert np.isfinite(uv).all(), "board outside the camera's valid field of view"
    u0, v0 = np.clip(np.floor(uv.min(axis=0)).astype(int) - 2, 0, None)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 3, [hi.width, hi.height])
    v, u = np.mgrid[v0:v1, u0:u1]
    rays = hi.unproject(np.stack([u.ravel(), v.ravel()], axis=1))
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (n @ t) / (rays @ n)
        p = (rays * s[:, None] - t) @ R
    x, y = p[:, 0] / SQUARE_M, p[:, 1] / SQUARE_M
    board = (s > 0) & (x >= -1) & (x < COLS) & (y >= -1) & (y < ROWS)
    margin = (s > 0) & (x >= -2) & (x < COLS + 1) & (y >= -2) & (y < ROWS + 1)
    dark = (np.floor(x) + np.floor(y)) % 2 == 0
    image = np.full(hi.shape, 110.0, np.float32)
    image[v0:v1, u0:u1] = np.where(board, np.where(dark, 20.0, 235.0), np.where(margin, 235.0, 110.0)).reshape(v.shape)
    image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    return np.repeat(image.round().astype(np.uint8)[..., None], 3, axis=2)


@pytest.fixture(scope="module")
def radtan_images():
    return [render_board(RADTAN, T) for T in board_poses(10)]


def covered_radius_px(camera, images):
    """Largest distance from the principal point at which the board's corners were detected."""
    radius = 0.0
    for image in images:
        c = detect_corners(image, COLS, ROWS)
        if c is not None:
            radius = max(radius, float(np.max(np.hypot(c[:, 0, 0] - camera.cx, c[:, 0, 1] - camera.cy))))
    return radius


def max_projection_difference_px(true, estimated, radius_px):
    """Largest pixel difference between the two models over the image disc the board covered."""
    v, u = np.mgrid[0 : true.height : 4, 0 : true.width : 4]
    uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    uv = uv[np.hypot(uv[:, 0] - true.cx, uv[:, 1] - true.cy) <= radius_px]
    return float(np.max(np.linalg.norm(estimated.project(true.unproject(uv)) - uv, axis=1)))


def test_radtan_calibration_recovers_the_camera(radtan_images):
    names = [f"view{i}" for i in range(len(radtan_images))]
    result = calibrate_images(radtan_images, names, COLS, ROWS, SQUARE_M, model="radtan")
    cam = result.camera
    assert len(result.used) == len(radtan_images) and result.rms_px < 0.5
    assert cam.fx == pytest.approx(RADTAN.fx, rel=0.01) and cam.fy == pytest.approx(RADTAN.fy, rel=0.01)
    assert abs(cam.cx - RADTAN.cx) < 2 and abs(cam.cy - RADTAN.cy) < 2
    assert cam.k1 == pytest.approx(RADTAN.k1, abs=0.03)
    # k2/k3 trade off against each other; the distortion *function* is what must match.
    radius = covered_radius_px(RADTAN, radtan_images)
    assert radius > 220
    assert max_projection_difference_px(RADTAN, cam, radius) < 1.0


def test_check_retargets_to_the_kinect_camera(radtan_images):
    names = [f"view{i}" for i in range(len(radtan_images))]
    cam = calibrate_images(radtan_images, names, COLS, ROWS, SQUARE_M).camera
    report = check_against_target(radtan_images, names, cam, KINECT, COLS, ROWS, SQUARE_M)
    assert report["views_used"] >= 3
    assert abs(report["fx_error_pct"]) < 1.0 and abs(report["fy_error_pct"]) < 1.0
    assert abs(report["cx_error_px"]) < 3 and abs(report["cy_error_px"]) < 3
    assert abs(report["recovered"]["distortion"][0]) < 0.05  # the retargeted images are undistorted
    # A wrong calibration (no distortion) does not pass the same check.
    wrong = RadTanCamera(640, 480, cam.fx, cam.fy, cam.cx, cam.cy)
    bad = check_against_target(radtan_images, names, wrong, KINECT, COLS, ROWS, SQUARE_M)
    assert abs(bad["recovered"]["distortion"][0]) > 0.1


def test_fisheye_calibration_recovers_the_camera():
    images = [render_board(FISHEYE, T) for T in board_poses(8, seed=1)]
    result = calibrate_images(images, [str(i) for i in range(len(images))], COLS, ROWS, SQUARE_M, model="fisheye")
    cam = result.camera
    assert cam.model == "fisheye" and result.rms_px < 0.5
    assert cam.fx == pytest.approx(FISHEYE.fx, rel=0.01) and cam.fy == pytest.approx(FISHEYE.fy, rel=0.01)
    radius = covered_radius_px(FISHEYE, images)
    assert max_projection_difference_px(FISHEYE, cam, radius) < 1.0


def test_command_writes_mononav_intrinsics(tmp_path, radtan_images, capsys):
    folder = tmp_path / "board"
    folder.mkdir()
    for i, image in enumerate(radtan_images[:6]):
        cv2.imwrite(str(folder / f"img{i}.png"), image)
    cv2.imwrite(str(folder / "blank.png"), np.full((480, 640, 3), 128, np.uint8))
    out = tmp_path / "intrinsics.json"
    status = main(["calibrate", str(folder / "*.png"), "--board", "chessboard", "--cols", "9", "--rows", "6",
                   "--square-mm", "30", "--output", str(out), "--check"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "blank.png: chessboard not found" in captured.err
    assert "check (kinect): retargeted images calibrate to fx=" in captured.out
    data = json.loads(out.read_text())
    assert {"RMS", "CameraMatrix", "DistortionCoefficients", "NewCameraMatrix", "ROI"} <= set(data)
    assert len(data["DistortionCoefficients"]) == 5 and data["RMS"] < 0.5 and data["Images"] == 6
    cam = load_intrinsics_json(out)
    assert cam.model == "radtan" and cam.fx == pytest.approx(RADTAN.fx, rel=0.01)
    assert abs(data["Check"]["fx_error_pct"]) < 1.0


def test_command_errors(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path / "*.png"), "--cols", "9", "--rows", "6", "--square-mm", "30"]) == 2
    assert "no files match" in capsys.readouterr().err
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((48, 64, 3), 128, np.uint8))
    assert main(["calibrate", str(blank), "--cols", "9", "--rows", "6", "--square-mm", "30"]) == 2
    assert "chessboard with 9x6 inner corners found in 0 of 1 images; need at least 3" in capsys.readouterr().err
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"nope")
    assert main(["calibrate", str(broken), "--cols", "9", "--rows", "6", "--square-mm", "30"]) == 2
    assert "broken.jpg: unreadable image" in capsys.readouterr().err
    assert main(["calibrate", str(blank), "--cols", "1", "--rows", "6", "--square-mm", "30"]) == 2
    assert "at least 2x2 inner corners" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["calibrate", str(blank), "--cols", "9", "--rows", "6", "--square-mm", "-3"])
    assert "expected a positive float" in capsys.readouterr().err
    with pytest.raises(InputError, match="differ in size"):
        calibrate_images([np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)], ["a", "b"], 9, 6, 0.03)
