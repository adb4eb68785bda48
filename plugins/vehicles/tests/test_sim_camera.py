"""The simulator camera: exact depth, the distortion model, latency, textures and artifacts."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.camera import KINECT, PinholeCamera
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.geometry import pose_2d, transform_points
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle

SMALL = WOLFWHOOP_WT05.scaled(160, 120).to_dict()
WALL_HALF_THICKNESS_M = 0.05  # worlds.WALL_THICKNESS_M / 2: walls are centred on their lines


def make(seed=0, **sections):
    cfg = {"world": {"family": "straight-hallway", "length_m": 12.0}, "camera": {"intrinsics": SMALL}}
    for key, value in sections.items():
        cfg[key] = {**cfg.get(key, {}), **value} if isinstance(value, dict) else value
    return SimVehicle(SimVehicle.Params.model_validate(cfg), Context(seed=seed))


def test_end_wall_depth_is_exact_within_1cm():
    v = make()
    # Camera 4.5 m before the end wall line at x = 12, looking along +x, level.
    T_world_camera = pose_2d(7.5, 0.3, 1.0, 0.0) @ v.T_body_camera
    depth = v.render_depth(KINECT, T_world_camera)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    expected = 12.0 - WALL_HALF_THICKNESS_M - 7.5
    centre = depth[200:280, 280:360]  # the end wall fills the middle of the view
    assert np.nanmax(np.abs(centre - expected)) < 0.01
    # A fronto-parallel wall has one z-depth everywhere, not one range.
    assert np.nanstd(centre) < 1e-3


def test_side_wall_depth_in_the_distorted_camera():
    v = make()
    # Looking left (yaw 90 deg) at the wall at y = +1.25 from y = 0.25.
    T_world_camera = pose_2d(5.0, 0.25, 1.2, np.pi / 2) @ v.T_body_camera
    depth = v.render_depth(v.camera, T_world_camera)
    cam = v.camera
    expected = 1.25 - WALL_HALF_THICKNESS_M - 0.25
    assert abs(depth[int(cam.cy), int(cam.cx)] - expected) < 0.01


def test_rendered_points_lie_on_the_world_surfaces():
    """Depth per pixel along the camera model's own (distorted) rays lands on the mesh."""
    v = make(camera={"render_scale": 1.0})
    v.start()
    obs = v.observe()
    assert obs.frame is not None
    cam = v.camera
    depth = obs.ground_truth.depth_m
    rays = cam.ray_directions().reshape(-1, 3)
    z = depth.reshape(-1)
    ok = np.isfinite(z)
    points_camera = rays[ok] * (z[ok] / rays[ok, 2])[:, None]
    points_world = transform_points(obs.ground_truth.T_world_camera, points_camera)
    assert ok.mean() > 0.99  # a closed hallway: every ray hits something
    assert np.max(v.scene.distance(points_world)) < 2e-3


def test_distortion_round_trip_pixel_ray_pixel():
    cam = WOLFWHOOP_WT05
    v, u = np.mgrid[0 : cam.height : 7, 0 : cam.width : 7]
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    back = cam.project(cam.unproject(pixels))
    ok = np.isfinite(back).all(axis=1)
    assert ok.mean() > 0.99
    assert np.max(np.abs(back[ok] - pixels[ok])) < 1e-6
    # and the model really distorts: a pinhole with the same K puts corner rays elsewhere
    corner = np.array([[5.0, 5.0]])
    assert np.linalg.norm(cam.pinhole().project(cam.unproject(corner)) - corner) > 5.0


def test_frames_arrive_after_the_latency_with_the_capture_pose():
    v = make(odometry={"enabled": False}, camera={"latency_s": 0.12, "frame_rate_hz": 4.0})
    v.start()
    v.observe()  # drain the takeoff frames
    t_start = v.clock_s()
    sp = Setpoint(0.5, 0.0, 0.0, 0.4, 0.05)
    seen = []
    for _ in range(30):
        v.apply(sp)
        obs = v.observe()
        if obs.frame is not None:
            seen.append((v.clock_s(), obs))
    assert len(seen) >= 4
    for now, obs in seen:
        f = obs.frame
        # delivered no earlier than capture + latency, and within one apply of it
        assert now - f.timestamp_s >= 0.12 - 1e-9 and now - f.timestamp_s < 0.12 + 0.05 + 1e-9
        # the frame pose is the capture-time pose, not the current one (the vehicle moved)
        assert np.allclose(f.T_world_camera, obs.ground_truth.T_world_camera, atol=1e-9)  # odometry off
        if f.timestamp_s > t_start + 0.5:  # once at speed it moves ~6 cm during the latency
            now_camera = obs.state.T_world_body @ v.T_body_camera
            assert now_camera[0, 3] - f.T_world_camera[0, 3] > 0.04
    stamps = [obs.frame.timestamp_s for _, obs in seen]
    assert np.allclose(np.diff(stamps), 0.25, atol=0.011)  # 4 Hz, on the 10 ms physics grid


def test_frame_pose_is_the_estimate_and_ground_truth_the_truth():
    v = make(odometry={"velocity_scale_error_std": 0.2})
    v.start()
    for _ in range(12):
        v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.25))
    obs = v.observe()
    est, true = obs.frame.T_world_camera, obs.ground_truth.T_world_camera
    assert np.linalg.norm(est[:3, 3] - true[:3, 3]) > 0.05  # odometry drifted
    assert np.allclose(obs.state.T_world_body, v._odometry.estimate.T_world_body())


def _gradient_energy(image):
    g = image.astype(np.float32).mean(axis=2)
    return float(np.mean(np.abs(np.diff(g, axis=1))) + np.mean(np.abs(np.diff(g, axis=0))))


def test_textured_walls_have_more_structure_than_white_walls():
    art = {"artifacts": {"noise_std": 0.0}}
    T = pose_2d(5.0, 0.0, 1.0, np.pi / 2)  # facing the left wall from the centre line
    textured = make(camera=art)
    white = make(camera=art, world={"texture": "white-walls"})
    img_t, _ = textured.renderer.render(textured.camera, T @ textured.T_body_camera)
    img_w, _ = white.renderer.render(white.camera, T @ white.T_body_camera)
    assert img_t.dtype == np.uint8 and img_t.shape == (120, 160, 3)
    wall = (slice(45, 75), slice(60, 100))  # the centre of the view sees only the wall
    assert _gradient_energy(img_t[wall]) > 5 * _gradient_energy(img_w[wall])
    assert img_t[wall].std() > 5 * img_w[wall].std()


def test_analog_artifacts_change_frames_deterministically():
    heavy = {"artifacts": {"noise_std": 6.0, "blobs_per_frame": 3.0, "overexposure_probability": 1.0}}
    clean = make(camera={"artifacts": {"noise_std": 0.0}})
    a, b = make(camera=heavy), make(camera=heavy)
    frames = []
    for v in (clean, a, b):
        v.start()
        frames.append(v.observe().frame.image)
    assert np.array_equal(frames[1], frames[2])
    assert np.mean(frames[1]) > np.mean(frames[0]) + 20  # overexposed
    assert np.mean(np.abs(frames[1].astype(int) - frames[0])) > 10


def test_render_scale_renders_smaller_and_upsamples():
    full = make(camera={"render_scale": 1.0, "artifacts": {"noise_std": 0.0}})
    half = make(camera={"render_scale": 0.5, "artifacts": {"noise_std": 0.0}})
    images = []
    for v in (full, half):
        v.start()
        f = v.observe().frame
        assert f.image.shape == (120, 160, 3)
        images.append(f.image.astype(float))
    assert half.renderer.rays_cast == 80 * 60 and full.renderer.rays_cast == 160 * 120
    assert np.mean(np.abs(images[0] - images[1])) < 8  # the same view, only softer


def test_render_depth_any_pinhole_any_pose():
    v = make()
    cam = PinholeCamera(40, 30, 30.0, 30.0, 19.5, 14.5)
    T = pose_2d(3.0, 0.0, 0.5, 0.3) @ v.T_body_camera
    d = v.render_depth(cam, T)
    assert d.shape == (30, 40) and np.all(np.isfinite(d)) and np.all(d > 0)
    assert v.render_depth(cam, T).tobytes() == d.tobytes()
    with pytest.raises(Exception):
        v.render_depth(cam, np.eye(3))
