"""Camera models: round trips, named cameras, the MonoNav intrinsics.json format."""

import json

import numpy as np
import pytest

from core_helpers import DEMO
from mononav_core.camera import (
    KINECT, FisheyeCamera, PinholeCamera, RadTanCamera, camera_from_dict, load_intrinsics_json,
    save_intrinsics_json,
)

from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera

MODELS = [
    KINECT,
    WOLFWHOOP_WT05,
    FisheyeCamera(640, 480, 190.0, 190.0, 320.0, 240.0, k1=0.02, k2=-0.01, k3=0.002, k4=0.0),
]


@pytest.mark.parametrize("camera", MODELS, ids=lambda c: c.model)
def test_pixel_ray_pixel_round_trip(camera):
    v, u = np.mgrid[0 : camera.height : 7, 0 : camera.width : 7]
    pixels = np.stack([u.ravel(), v.ravel()], 1).astype(float)
    rays = camera.unproject(pixels)
    assert np.allclose(np.linalg.norm(rays, axis=1), 1.0)
    assert np.allclose(camera.project(rays * 3.0), pixels, atol=1e-6)


@pytest.mark.parametrize("camera", MODELS, ids=lambda c: c.model)
def test_ray_directions_cached_and_consistent(camera):
    rays = camera.ray_directions()
    assert rays.shape == (camera.height, camera.width, 3)
    assert camera.ray_directions() is rays
    assert np.allclose(rays[10, 20], camera.unproject([[20, 10]])[0])


def test_points_behind_camera_do_not_project():
    uv = WOLFWHOOP_WT05.project([[0.0, 0.0, -1.0], [0.1, 0.0, 1.0]])
    assert np.isnan(uv[0]).all() and np.isfinite(uv[1]).all()


def test_kinect_named_camera_and_fov():
    assert (KINECT.width, KINECT.height, KINECT.fx, KINECT.fy, KINECT.cx, KINECT.cy) == (640, 480, 525, 525, 319.5, 239.5)
    h, v = KINECT.field_of_view_deg()
    assert h == pytest.approx(2 * np.degrees(np.arctan(320 / 525)), abs=0.01)
    assert v == pytest.approx(2 * np.degrees(np.arctan(240 / 525)), abs=0.01)
    # The fish-eye sees much more than the Kinect: the paper's narrow-view limitation.
    assert WOLFWHOOP_WT05.field_of_view_deg()[0] > 100


def test_scaled_camera_keeps_rays_of_pixel_centres():
    half = KINECT.scaled(320, 240)
    assert half.fx == pytest.approx(262.5) and half.cx == pytest.approx(159.5)
    # The centre of source pixels 2i, 2i+1 is the centre of target pixel i.
    assert np.allclose(half.unproject([[10, 20]]), KINECT.unproject([[20.5, 40.5]]))


def test_camera_dict_round_trip():
    for cam in MODELS:
        assert camera_from_dict(cam.to_dict()) == cam
    with pytest.raises(ValueError, match="unknown camera model"):
        camera_from_dict({"model": "orthographic"})
    with pytest.raises(ValueError, match="focal"):
        PinholeCamera(10, 10, -1, 1, 5, 5)


def test_intrinsics_json_round_trip(tmp_path):
    path = tmp_path / "intrinsics.json"
    save_intrinsics_json(WOLFWHOOP_WT05, path, rms=0.3)
    assert load_intrinsics_json(path) == WOLFWHOOP_WT05
    data = json.loads(path.read_text())
    assert set(data) >= {"RMS", "CameraMatrix", "DistortionCoefficients"}


def test_bad_intrinsics_file_names_the_file(tmp_path):
    bad = tmp_path / "intrinsics.json"
    bad.write_text('{"DistortionCoefficients": [0, 0, 0, 0, 0]}')
    with pytest.raises(ValueError, match="intrinsics.json.*CameraMatrix"):
        load_intrinsics_json(bad)
    with pytest.raises(ValueError, match="not a MonoNav intrinsics.json"):
        load_intrinsics_json(tmp_path / "missing.json")


@pytest.mark.skipif(not DEMO.exists(), reason="shared demo dataset (../shared/datasets/mononav-demo-hallway) not present")
def test_demo_intrinsics_match_shipped_wolfwhoop_numbers():
    # The original's file has no size keys: the size comes from its images.
    cam = load_intrinsics_json(DEMO / "intrinsics.json", image_dir=DEMO / "crazyflie-rgb-images")
    assert isinstance(cam, RadTanCamera)
    assert cam == WOLFWHOOP_WT05
