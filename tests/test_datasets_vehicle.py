"""The ``dataset`` vehicle: playback of MonoNav and TUM recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mononav_core.config import validate_model
from mononav_core.errors import ConfigError, InputError
from mononav_core.interfaces import GROUND_TRUTH, Context
from mononav_core.plugins import PluginRegistry
from mononav_core.retarget import Retargeter
from mononav_core.types import Setpoint

_HERE = Path(__file__).resolve().parent


import mononav_fixture  # noqa: E402
import tum_fixture  # noqa: E402
SETPOINT = Setpoint(0.5, 0.0, 0.3, 1.0, 0.2)


def make_vehicle(**params):
    cls = PluginRegistry().load("vehicles", "dataset")
    return cls(cls.Params(**params), Context())


def play(vehicle):
    vehicle.start()
    out = []
    while not vehicle.finished():
        obs = vehicle.observe()
        again = vehicle.observe()
        assert again.frame is None  # a frame is delivered once
        out.append(obs)
        vehicle.apply(SETPOINT)
    return out


def test_registered_and_plays_mononav(tmp_path):
    mononav_fixture.write_sample(tmp_path, n=4, kinect=False)
    v = make_vehicle(path=tmp_path)
    assert v.commands_ignored and v.is_simulated
    assert GROUND_TRUTH not in v.provides  # no depth in this recording
    obs = play(v)
    assert [o.frame.index for o in obs] == [0, 1, 2, 3]
    assert all(o.ground_truth is None for o in obs)
    for o, T in zip(obs, mononav_fixture._poses(4)):
        np.testing.assert_allclose(o.frame.T_world_camera, T, atol=1e-12)
        np.testing.assert_allclose(o.state.T_world_body @ v.T_body_camera, T, atol=1e-12)
        assert o.state.time_s == o.frame.timestamp_s
    # Recorded motion: 0.3 m forward per 0.25 s along a path turning left.
    assert obs[0].state.velocity_body_m_s[0] == pytest.approx(np.hypot(0.3, 0.05) / 0.25, rel=0.05)
    assert obs[0].state.yaw_rate_rad_s == pytest.approx(0.1 / 0.25)
    assert v.clock_s() == 0.75 and v.finished()
    np.testing.assert_allclose(v.default_goal_world_m, [0.9, 0.15, 1.0], atol=1e-9)
    assert v.true_state() is None  # MonoNav poses are estimates


def test_range_and_stride(tmp_path):
    mononav_fixture.write_sample(tmp_path, n=6, kinect=False)
    assert [o.frame.index for o in play(make_vehicle(path=tmp_path, start=1, stop=6, stride=2))] == [1, 3, 5]
    with pytest.raises(ConfigError, match=r"vehicle: (Value error, )?stop \(2\) must be greater than start \(3\)"):
        validate_model(type(make_vehicle(path=tmp_path)).Params, {"path": str(tmp_path), "start": 3, "stop": 2}, "vehicle", tmp_path)
    with pytest.raises(InputError, match="no frames in the range"):
        make_vehicle(path=tmp_path, start=10)


def test_config_path_is_relative_to_the_config(tmp_path):
    mononav_fixture.write_sample(tmp_path / "rec", n=2, kinect=False)
    cls = PluginRegistry().load("vehicles", "dataset")
    params = validate_model(cls.Params, {"path": "rec", "format": "mononav"}, "vehicle", tmp_path)
    assert params.path == (tmp_path / "rec").resolve()
    with pytest.raises(ConfigError, match=r"vehicle\.format: Input should be 'auto', 'mononav', 'tum' or 'rosbag'"):
        validate_model(cls.Params, {"path": "rec", "format": "kitti"}, "vehicle", tmp_path)


def test_kinect_images_give_ground_truth_depth(tmp_path):
    images, depths = mononav_fixture.write_sample(tmp_path, n=3, kinect=True)
    raw = make_vehicle(path=tmp_path)
    assert GROUND_TRUTH not in raw.provides  # depth is in another camera than the raw images
    v = make_vehicle(path=tmp_path, images="kinect")
    assert GROUND_TRUTH in v.provides
    obs = play(v)
    for o, depth in zip(obs, depths):
        gt = o.ground_truth
        assert gt.render_depth is None and gt.depth_m.shape == depth.shape
        ok = np.isfinite(depth)
        np.testing.assert_allclose(gt.depth_m[ok], depth[ok], atol=6e-4)
        np.testing.assert_allclose(gt.T_world_camera, o.frame.T_world_camera)
    # The loop's plumbing: ground truth into a view by Retargeter.remap_depth (identity here).
    r = Retargeter(v.camera, v.camera)
    view_depth = r.remap_depth(obs[0].ground_truth.depth_m)
    assert np.nanmax(np.abs(view_depth - obs[0].ground_truth.depth_m)) < 1e-5


def test_kinect_images_need_recorded_depth(tmp_path):
    mononav_fixture.write_sample(tmp_path, n=2, kinect=False)
    with pytest.raises(InputError, match="images: kinect needs the recorded depth"):
        make_vehicle(path=tmp_path, images="kinect")


def test_plays_tum_with_ground_truth(tmp_path):
    tum_fixture.write_tum(tmp_path, n=4)
    v = make_vehicle(path=tmp_path)
    assert GROUND_TRUTH in v.provides
    obs = play(v)
    assert len(obs) == 4
    assert all(o.ground_truth is not None and o.ground_truth.depth_m.shape == (tum_fixture.H, tum_fixture.W) for o in obs)
    assert v.true_state() is not None


def test_image_size_mismatch_is_reported(tmp_path):
    mononav_fixture.write_sample(tmp_path, n=2, kinect=False)
    from mononav_core.camera import KINECT, save_intrinsics_json

    save_intrinsics_json(KINECT, tmp_path / "intrinsics.json")
    v = make_vehicle(path=tmp_path)
    v.start()
    with pytest.raises(InputError, match=r"crazyflie_frame-000000\.rgb\.jpg: image is 64x48, the camera is 640x480"):
        v.observe()


def test_generated_recording_is_geometrically_consistent(tmp_path):
    """Pixels of frame 0 lifted with the recorded depth and pose land on the same wall texture in
    frame 6 (what multi-view depth estimation needs from the combination-test recording)."""
    from mononav_core.datasets.mononav import read_mononav
    from mononav_core.geometry import invert, transform_points
    from mononav_vehicles.dataset import synthetic_recording

    rec = read_mononav(synthetic_recording(tmp_path / "syn"))
    cam = rec.depth_camera
    a, b = rec[0], rec[6]
    img_a, img_b, depth_a = a.load_depth_image(), b.load_depth_image(), a.load_depth()
    v, u = np.mgrid[10:86:4, 10:118:4]
    rays = cam.ray_directions()[v, u]

    def photometric_error(depth_scale):
        points_a = rays * (depth_scale * depth_a[v, u] / rays[..., 2])[..., None]
        points_b = transform_points(invert(b.T_world_camera) @ a.T_world_camera, points_a.reshape(-1, 3))
        uv = cam.project(points_b)
        inside = np.all((uv >= 0) & (uv <= [cam.width - 1, cam.height - 1]), axis=1)
        assert inside.mean() > 0.3
        ub, vb = np.round(uv[inside]).astype(int).T
        return np.abs(img_a[v, u].reshape(-1, 3)[inside].astype(int) - img_b[vb, ub].astype(int)).mean()

    right, wrong = photometric_error(1.0), photometric_error(1.3)
    assert right < 0.5 * wrong, (right, wrong)
