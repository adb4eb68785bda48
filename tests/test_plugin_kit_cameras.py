"""Camera specs: one parser, named cameras contributed by plugins, intrinsics files that say
what is wrong with them, and equivalence with OpenCV's own projection."""

import json

import cv2
import numpy as np
import pytest

from mononav_core.camera import (
    KINECT, FisheyeCamera, RadTanCamera, camera_from_dict, camera_from_spec, camera_names, load_intrinsics_json,
    named_camera,
)


def _write(path, **data):
    base = {"CameraMatrix": [[200.0, 0, 160], [0, 200.0, 120], [0, 0, 1]], "DistortionCoefficients": [0.1, -0.05, 0, 0, 0]}
    base.update(data)
    path.write_text(json.dumps(base))
    return path


@pytest.mark.parametrize("change, match", [
    ({"CameraMatrix": [[0.0, 0, 160], [0, 200.0, 120], [0, 0, 1]], "Width": 320, "Height": 240}, "focal"),
    ({"CameraMatrix": [[float("nan"), 0, 160], [0, 200.0, 120], [0, 0, 1]], "Width": 320, "Height": 240}, "finite"),
    ({"Width": "wide", "Height": 240}, "width must be a whole number"),
    ({"Width": 320.5, "Height": 240}, "width must be a whole number"),
    ({"Width": 320}, "both Width and Height"),
    ({"Width": 320, "Height": 240, "Model": "kannala"}, "unknown Model 'kannala'"),
    ({}, "no Width/Height"),
])
def test_bad_intrinsics_are_one_line_naming_the_file(tmp_path, change, match):
    path = _write(tmp_path / "intrinsics.json", **change)
    with pytest.raises(ValueError, match=match) as err:
        load_intrinsics_json(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_intrinsics_without_size_take_it_from_the_images(tmp_path):
    import imageio.v2 as imageio

    images = tmp_path / "rgb"
    images.mkdir()
    imageio.imwrite(images / "frame-000000.png", np.zeros((240, 320, 3), np.uint8))
    cam = load_intrinsics_json(_write(tmp_path / "intrinsics.json"), image_dir=images)
    assert isinstance(cam, RadTanCamera) and (cam.width, cam.height) == (320, 240)
    assert load_intrinsics_json(tmp_path / "intrinsics.json", width=64, height=48).shape == (48, 64)


def test_camera_spec_names_and_mappings():
    assert camera_from_spec("kinect") is KINECT
    assert camera_from_spec(KINECT.to_dict()) == KINECT
    with pytest.raises(ValueError, match=r"^retarget.camera: unknown camera 'kinetc'; did you mean 'kinect'\?"):
        camera_from_spec("kinetc", "retarget.camera")
    with pytest.raises(ValueError, match="^x: not a camera"):
        camera_from_spec({"model": "pinhole", "width": 10}, "x")
    with pytest.raises(ValueError, match="fx must be a finite number"):
        camera_from_dict({"model": "pinhole", "width": 10, "height": 10, "fx": "a", "fy": 1, "cx": 1, "cy": 1})


def test_vehicle_cameras_come_from_the_vehicles_plugin():
    pytest.importorskip("mononav_vehicles", reason="mononav-vehicles is not installed")
    import mononav_core.camera as core_camera

    assert "wolfwhoop-wt05" not in core_camera.NAMED_CAMERAS  # not core knowledge
    assert "wolfwhoop-wt05" in camera_names()
    cam = named_camera("wolfwhoop-wt05")
    assert isinstance(cam, RadTanCamera) and cam.width == 640 and cam.field_of_view_deg()[0] > 100


def _points(n=400, seed=0, max_angle_rad=1.0):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0, max_angle_rad, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(0.5, 5.0, n)
    return np.stack([r * np.sin(theta) * np.cos(phi), r * np.sin(theta) * np.sin(phi), r * np.cos(theta)], 1)


RADTAN = RadTanCamera(640, 480, 210.24, 211.48, 318.5, 252.5, k1=0.1994, k2=-0.2074, p1=0.0007, p2=0.0008, k3=0.0479)
FISHEYE = FisheyeCamera(640, 480, 190.0, 191.0, 321.0, 238.0, k1=0.02, k2=-0.01, k3=0.002, k4=-0.0005)


@pytest.mark.parametrize("camera", [KINECT, RADTAN], ids=["pinhole", "radtan"])
def test_projection_equals_cv2_projectPoints(camera):
    pts = _points(max_angle_rad=0.6)
    ours = camera.project(pts)
    keep = np.isfinite(ours).all(axis=1)
    assert keep.mean() > 0.9
    dist = getattr(camera, "distortion", np.zeros(5))
    theirs, _ = cv2.projectPoints(pts[keep].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, dist)
    np.testing.assert_allclose(ours[keep], theirs.reshape(-1, 2), atol=1e-9)


def test_fisheye_projection_equals_cv2_fisheye_projectPoints():
    pts = _points(max_angle_rad=1.3)
    ours = FISHEYE.project(pts)
    assert np.isfinite(ours).all()
    theirs, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), FISHEYE.K, FISHEYE.distortion)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("camera", [RADTAN, FISHEYE], ids=["radtan", "fisheye"])
def test_unprojection_equals_cv2_undistortPoints(camera):
    v, u = np.mgrid[40:440:23, 40:600:23]
    pixels = np.stack([u.ravel(), v.ravel()], 1).astype(np.float64)
    rays = camera.unproject(pixels)
    ours = rays[:, :2] / rays[:, 2:3]
    fisheye = camera.model == "fisheye"
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    undistort = cv2.fisheye.undistortPoints if fisheye else cv2.undistortPoints
    theirs = undistort(pixels.reshape(-1, 1, 2), camera.K, camera.distortion, criteria=criteria).reshape(-1, 2)
    # Compare where OpenCV's iteration converged (its answer projects back onto the pixel):
    # near the corners of a strong lens it can run away, which our Newton solve does not.
    project = cv2.fisheye.projectPoints if fisheye else cv2.projectPoints
    back, _ = project(np.c_[theirs, np.ones(len(theirs))].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, camera.distortion)
    converged = np.linalg.norm(back.reshape(-1, 2) - pixels, axis=1) < 1e-6
    assert converged.mean() > 0.8
    np.testing.assert_allclose(ours[converged], theirs[converged], atol=1e-8)
    # And ours always projects back onto the pixel, converged or not.
    np.testing.assert_allclose(camera.project(rays), pixels, atol=1e-6)


def _remap_by_projection(source, target, R):
    """The lookup computed directly with the camera model (what build_remap did before OpenCV)."""
    rays = target.ray_directions().reshape(-1, 3) @ R.T
    uv = source.project(rays)
    out = ~np.isfinite(uv).all(axis=1)
    out |= (uv[:, 0] < -0.5) | (uv[:, 0] > source.width - 0.5) | (uv[:, 1] < -0.5) | (uv[:, 1] > source.height - 0.5)
    uv[out] = np.nan
    return uv[:, 0].reshape(target.shape).astype(np.float32), uv[:, 1].reshape(target.shape).astype(np.float32)


@pytest.mark.parametrize("source", [RADTAN, FISHEYE, KINECT.scaled(320, 240)], ids=["radtan", "fisheye", "pinhole"])
@pytest.mark.parametrize("yaw_deg, pitch_deg", [(0, 0), (45, 10), (-60, 0), (95, 0)])
def test_opencv_remap_equals_the_camera_model(source, yaw_deg, pitch_deg):
    from mononav_core.retarget import build_remap, view_rotation

    target = KINECT.scaled(160, 120)
    R = view_rotation(yaw_deg, pitch_deg)
    table = build_remap(source, target, R)
    ref_x, ref_y = _remap_by_projection(source, target, R)
    # Same masks (behind the camera, past the fold-over radius, outside the image) and the same
    # sample positions: float32-exact on these cameras (fisheye at 95 deg sees behind its image plane).
    np.testing.assert_array_equal(np.isnan(table.map_x), np.isnan(ref_x))
    np.testing.assert_allclose(table.map_x, ref_x, atol=1e-3, equal_nan=True)
    np.testing.assert_allclose(table.map_y, ref_y, atol=1e-3, equal_nan=True)
