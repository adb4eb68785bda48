"""The ground-truth depth of pinhole views from block corners (sim/block_depth.py) against a ray
cast of every pixel: the same depth to float32 rounding, the same holes, fewer rays."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.camera import KINECT
from mononav_core.geometry import pose_2d, rotation_x, rotation_y
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle
from mononav_vehicles.sim.render import Renderer

FAMILIES = ("t-intersection", "open-hall-columns", "curved-hallway", "dead-end")


def vehicle(family="t-intersection", block_px=4, **world):
    params = {"world": {"family": family, "random_obstacles": 3, **world}, "ground_truth_block_px": block_px}
    return SimVehicle(SimVehicle.Params.model_validate(params), Context(seed=5))


def poses(v, n, rng):
    """Camera poses along the corridor from the start towards the default goal (or 8 m ahead),
    at random heights, headings and tilts: walls, floor, ceiling and obstacle edges in view."""
    start = np.array(v.world.start_xy_m, dtype=float)
    yaw0 = v.world.start_yaw_rad
    goal = v.default_goal_world_m
    end = goal[:2] if goal is not None else start + 8.0 * np.array([np.cos(yaw0), np.sin(yaw0)])
    out = []
    for f in np.linspace(0.0, 0.9, n):
        x, y = start + f * (end - start)
        T = pose_2d(x, y, rng.uniform(0.25, 1.6), yaw0 + rng.uniform(-1.2, 1.2)) @ v.T_body_camera
        tilt = np.eye(4)
        tilt[:3, :3] = rotation_x(rng.uniform(-0.3, 0.3)) @ rotation_y(rng.uniform(-0.2, 0.2))
        out.append(T @ tilt)
    return out


def assert_same_depth(exact, blocks):
    assert blocks.shape == exact.shape and blocks.dtype == np.float32
    assert np.array_equal(np.isnan(exact), np.isnan(blocks)), "the holes (no hit) differ"
    rel = np.abs(blocks - exact) / exact
    # float32 rounding: ~1e-7 of the range, up to ~6e-6 where a ray grazes a surface (the cast's
    # own rounding grows there); a missed occluder or a wrong plane would differ by > 1e-3.
    assert np.nanmax(rel, initial=0.0) < 1e-5


@pytest.mark.parametrize("family", FAMILIES)
def test_block_depth_matches_a_cast_of_every_pixel(family):
    v = vehicle(family)
    exact = Renderer(v.scene, depth_block_px=1)
    rng = np.random.default_rng(FAMILIES.index(family))
    for T in poses(v, 6, rng):
        for cam in (KINECT, KINECT.scaled(320, 240)):
            assert_same_depth(exact.depth(cam, T), v.render_depth(cam, T))


@pytest.mark.parametrize("block_px", [2, 8, 32])
def test_every_block_size_matches(block_px):
    v = vehicle(block_px=block_px)
    exact = Renderer(v.scene, depth_block_px=1)
    for T in poses(v, 3, np.random.default_rng(block_px)):
        assert_same_depth(exact.depth(KINECT, T), v.render_depth(KINECT, T))


def test_obstacle_corners_close_up_and_views_from_outside():
    """Box corners seen from 0.3-1 m (their silhouette vertices poke into blocks), and views from
    outside the world, half of whose rays hit nothing."""
    v = vehicle("straight-hallway", obstacles=[{"kind": "box", "center_xy_m": [4.0, 0.3], "size_m": [0.4, 0.4, 0.8]}],
                random_obstacles=0)
    exact = Renderer(v.scene, depth_block_px=1)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(12):
        a = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(0.45, 1.0)
        x, y = 4.0 + r * np.cos(a), 0.3 + r * np.sin(a)
        if v.scene.distance(np.array([[x, y, 0.6]]))[0] < 0.1:
            continue
        look = np.arctan2(0.3 + rng.uniform(-0.2, 0.2) - y, 4.0 + rng.uniform(-0.2, 0.2) - x)
        T = pose_2d(x, y, rng.uniform(0.3, 1.1), look) @ v.T_body_camera
        assert_same_depth(exact.depth(KINECT, T), v.render_depth(KINECT, T))
        checked += 1
    assert checked >= 6
    xs = v.world.vertices_m[:, 0]
    for yaw in (np.pi, np.pi + 0.5, 0.3):  # behind the start wall, looking back at it or away
        T = pose_2d(xs.min() - 2.0, 0.0, 1.0, yaw) @ v.T_body_camera
        exact_depth = exact.depth(KINECT, T)
        assert_same_depth(exact_depth, v.render_depth(KINECT, T))
    assert np.isnan(exact_depth).any()


def test_fewer_rays_are_cast_and_distorted_cameras_are_cast_per_pixel():
    v = vehicle()
    T = poses(v, 1, np.random.default_rng(0))[0]
    before = v.renderer.rays_cast
    v.render_depth(KINECT, T)
    assert v.renderer.rays_cast - before < 0.6 * KINECT.width * KINECT.height
    # The vehicle's own (distorted) camera has no affine 1/z: every pixel is cast, as before.
    exact = Renderer(v.scene, depth_block_px=1)
    before = v.renderer.rays_cast
    np.testing.assert_array_equal(v.render_depth(v.camera, T), exact.depth(v.camera, T))
    assert v.renderer.rays_cast - before == v.camera.width * v.camera.height


def test_frames_are_unchanged_by_the_block_size():
    """Only pinhole ground truth is rendered from blocks: the camera images, their depth, the
    poses and the physics are the same bytes with block_px 1 and 4."""
    runs = []
    for block_px in (1, 4):
        v = vehicle(block_px=block_px)
        v.start()
        got = []
        for i in range(12):
            obs = v.observe()
            if obs.frame is not None:
                got.append((obs.frame.image, obs.ground_truth.depth_m, obs.frame.T_world_camera, obs.state.T_world_body))
            v.apply(Setpoint(0.5, 0.0, 0.2 * np.cos(i), 0.4, 0.1))
        runs.append(got)
    assert len(runs[0]) == len(runs[1]) >= 3
    for a, b in zip(*runs):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_block_size_is_validated():
    with pytest.raises(ValidationError, match="ground_truth_block_px"):
        SimVehicle.Params.model_validate({"ground_truth_block_px": 3})


def test_default_episode_summary_is_the_same_with_every_pixel_cast():
    """The default config (oracle with the ZoeDepth error model, TSDF, horizon planner) flies the
    same episode with the block ground truth and with a cast of every pixel. The two ground
    truths differ by float32 rounding only; the oracle's error model (blob centres drawn among
    the nearest pixels) could in principle turn such a difference into another draw, so this is
    checked on an episode rather than assumed (on three 30 s episodes the summaries were equal)."""
    from pathlib import Path

    from mononav_core.config import load_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    config = Path(__file__).resolve().parents[3] / "configs" / "default.yaml"
    keys = ("outcome", "reason", "progress_to_goal", "min_true_clearance_m", "final_world_m", "distance_m", "steps", "frames")
    summaries = []
    for block_px in (1, 4):
        registry = PluginRegistry()
        sets = ["vehicle.world.family=t-intersection", "vehicle.world.random_obstacles=2", "vehicle.world.obstacles=[]",
                "seed=0", "run.max_time_s=8", f"vehicle.ground_truth_block_px={block_px}"]
        summary, _ = execute_run(load_config(str(config), registry, sets), registry, None, load_installed_hooks=False)
        summaries.append({k: summary.get(k) for k in keys})
    assert summaries[0]["frames"] > 20
    assert summaries[0] == summaries[1]


def test_thin_features_get_a_cast_of_every_pixel_by_default(tmp_path):
    """A 2 cm pole at 5 m is 2 px wide in the Kinect view: it could fall between block corners, so
    worlds with a feature under 0.1 m, and mesh worlds (unknown features), cast every pixel."""
    from mononav_core.open3d_loader import import_open3d

    def block_px(world, **extra):
        return SimVehicle.Params.model_validate({"world": world, **extra}, context={"config_dir": tmp_path}).resolved_ground_truth_block_px()

    assert block_px({}) == 4
    assert block_px({"family": "open-hall-columns", "random_obstacles": 5}) == 4
    assert block_px({"obstacles": [{"kind": "door-frame", "center_xy_m": [3.0, 0.0]}]}) == 4
    pole = {"obstacles": [{"kind": "column", "center_xy_m": [5.0, 0.3], "radius_m": 0.01}]}
    assert block_px(pole) == 1
    assert block_px({"obstacles": [{"kind": "box", "center_xy_m": [3.0, 0.0], "size_m": [0.5, 0.05, 1.0]}]}) == 1
    assert block_px(pole, ground_truth_block_px=4) == 4  # an explicit setting wins
    o3d = import_open3d()
    assert o3d.io.write_triangle_mesh(str(tmp_path / "room.ply"), o3d.geometry.TriangleMesh.create_box(6.0, 4.0, 2.5))
    assert block_px({"mesh_path": "room.ply"}) == 1

    # What the default guards against: the pole, seen from 5 m, with 4 px blocks forced on.
    v = vehicle("straight-hallway", block_px=None, random_obstacles=0, **pole)
    forced = vehicle("straight-hallway", block_px=4, random_obstacles=0, **pole)
    assert v.renderer._blocks is None and forced.renderer._blocks is not None
    misses = 0
    for dy in np.linspace(-0.05, 0.05, 6):  # slide the pole across the corner columns
        T = pose_2d(0.0, 0.3 + dy, 0.8, 0.0) @ v.T_body_camera
        exact = v.render_depth(KINECT, T)
        near = np.nansum(exact < 5.5)
        assert near > 0  # the exact cast sees the pole
        misses += int(np.nansum(forced.render_depth(KINECT, T) < 5.5) < near)
    assert misses > 0
