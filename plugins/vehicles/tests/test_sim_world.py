"""Simulator worlds: the procedural families, mesh files, and clear errors for bad parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.camera import save_intrinsics_json
from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.config import validate_model
from mononav_core.errors import ConfigError, InputError
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle
from mononav_vehicles.sim.params import WORLD_FAMILIES

SMALL = WOLFWHOOP_WT05.scaled(64, 48).to_dict()


def params(world=None, **top):
    return SimVehicle.Params.model_validate({"world": world or {}, "camera": {"intrinsics": SMALL}, **top})


def make(world=None, seed=0, **top):
    return SimVehicle(params(world, **top), Context(seed=seed))


@pytest.mark.parametrize("family", WORLD_FAMILIES)
def test_every_family_is_a_closed_world_with_a_free_start_and_goal(family):
    v = make({"family": family})
    goal = v.default_goal_world_m
    assert goal is not None and goal.shape == (3,)
    v.validate_goal(goal)  # the default goal is in free space
    state = v.start()
    depth = v.render_depth(WOLFWHOOP_WT05.scaled(64, 48), state.T_world_body @ v.T_body_camera)
    assert np.isfinite(depth).all(), "every ray from the start hits the world (floor, walls, ceiling)"
    for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):  # enclosed on all sides
        d = v.render_depth(WOLFWHOOP_WT05.scaled(16, 12), pose_2d(*state.position_m, yaw) @ v.T_body_camera)
        assert np.isfinite(d).all()


def test_paper_goal_is_the_t_intersection_default():
    v = make({"family": "t-intersection"})
    assert v.default_goal_world_m == pytest.approx([10.0, 5.0, 0.4])
    right = make({"family": "right-turn"})
    left = make({"family": "left-turn"})
    assert right.default_goal_world_m[1] == pytest.approx(-left.default_goal_world_m[1])


def test_dead_end_goal_is_free_but_walled_off():
    v = make({"family": "dead-end"})
    goal = v.default_goal_world_m
    v.validate_goal(goal)
    start = np.array([*v.world.start_xy_m, 0.4])
    direction = (goal - start) / np.linalg.norm(goal - start)
    t_hit = v.scene.cast(np.array([[*start, *direction]], np.float32))["t_hit"][0]
    assert t_hit < np.linalg.norm(goal - start) - 1.0


def test_world_seed_changes_the_open_hall_columns():
    a, b, c = (make({"family": "open-hall-columns"}, seed=s) for s in (1, 1, 2))
    assert np.array_equal(a.world.vertices_m, b.world.vertices_m)
    assert not np.array_equal(a.world.vertices_m, c.world.vertices_m)
    fixed = [make({"family": "open-hall-columns", "seed": 7}, seed=s) for s in (1, 2)]
    assert np.array_equal(fixed[0].world.vertices_m, fixed[1].world.vertices_m)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_obstacles_leave_the_configured_passage(seed):
    v = make({"family": "straight-hallway", "random_obstacles": 5, "obstacle_passage_m": 1.3}, seed=seed)
    # Across the corridor at every x, some point at flight height is 0.65 m from everything.
    ys = np.linspace(-1.25, 1.25, 251)
    for x in np.arange(2.0, 12.0, 0.1):
        d = v.scene.distance(np.stack([np.full_like(ys, x), ys, np.full_like(ys, 1.0)], axis=1))
        assert d.max() >= 0.65 - 0.02, f"no 1.3 m passage at x = {x:.1f} m (seed {seed})"


def test_random_obstacles_keep_start_and_goal_free():
    v = make({"family": "straight-hallway", "random_obstacles": 6}, seed=5)
    assert (v.world.material == 3).sum() > 0
    v.validate_goal(v.default_goal_world_m)


def test_explicit_obstacles_are_where_the_config_says():
    v = make(
        {
            "family": "straight-hallway",
            "obstacles": [
                {"kind": "box", "center_xy_m": [4.0, 0.0], "size_m": [0.5, 0.5, 1.0]},
                {"kind": "door-frame", "center_xy_m": [7.0, 0.0], "opening_width_m": 0.9},
            ],
        }
    )
    # box front face at x = 3.75: z-depth from x = 2.0 looking ahead at its centre
    cam = WOLFWHOOP_WT05.scaled(160, 120)
    d = v.render_depth(cam, pose_2d(2.0, 0.0, 0.5, 0.0) @ v.T_body_camera)
    assert d[int(round(cam.cy)), int(round(cam.cx))] == pytest.approx(1.75, abs=0.01)
    assert v.scene.free_space_problem((7.0, 0.0, 1.0), 0.07) is None  # through the opening
    assert v.scene.free_space_problem((7.0, 0.9, 1.0), 0.07) is not None  # inside a post
    assert v.scene.free_space_problem((7.0, 0.0, 2.3), 0.07) is not None  # the lintel


def _room_mesh(o3d):
    """A 6 x 4 x 2.5 m box room centred at x = 2 (a closed mesh, viewed from inside)."""
    box = o3d.geometry.TriangleMesh.create_box(6.0, 4.0, 2.5)
    box.translate((-1.0, -2.0, 0.0))
    box.compute_triangle_normals()
    box.compute_vertex_normals()
    return box


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl"])
def test_a_mesh_file_loads_as_the_world(tmp_path, suffix):
    from mononav_core.open3d_loader import import_open3d

    o3d = import_open3d()
    path = tmp_path / f"room{suffix}"
    assert o3d.io.write_triangle_mesh(str(path), _room_mesh(o3d))
    v = SimVehicle(
        SimVehicle.Params.model_validate({"world": {"mesh_path": path.name}, "camera": {"intrinsics": SMALL}}, context={"config_dir": tmp_path}),
        Context(seed=0, config_dir=tmp_path),
    )
    assert v.world.name.startswith("mesh:")
    v.start()
    cam = WOLFWHOOP_WT05.scaled(160, 120)
    d = v.render_depth(cam, pose_2d(0.0, 0.0, 1.0, 0.0) @ v.T_body_camera)
    assert d[int(round(cam.cy)), int(round(cam.cx))] == pytest.approx(5.0, abs=0.01)  # far wall x = 5
    ev = None
    for _ in range(40):
        ev = v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.25))
        if ev.collision:
            break
    assert ev.collision and ev.collision_point_world_m[0] == pytest.approx(5.0, abs=1e-3)
    with pytest.raises(ValueError, match="outside the world"):
        v.validate_goal(np.array([8.0, 0.0, 1.0]))
    v.validate_goal(np.array([3.0, 1.0, 1.0]))


def test_y_up_mesh_is_turned_z_up(tmp_path):
    from mononav_core.open3d_loader import import_open3d

    o3d = import_open3d()
    mesh = _room_mesh(o3d)
    v = np.asarray(mesh.vertices)
    mesh.vertices = o3d.utility.Vector3dVector(np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1))  # z-up -> y-up
    path = tmp_path / "room_yup.obj"
    o3d.io.write_triangle_mesh(str(path), mesh)
    sim = make({"mesh_path": str(path), "mesh_up_axis": "y"})
    lo, hi = sim.world.bounds_m
    assert lo == pytest.approx([-1.0, -2.0, 0.0], abs=1e-5) and hi == pytest.approx([5.0, 2.0, 2.5], abs=1e-5)


# -- bad input is a clear error ---------------------------------------------------------------
def one_line(data, tmp_path=Path(".")):
    with pytest.raises(ConfigError) as info:
        validate_model(SimVehicle.Params, data, "vehicle", tmp_path)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_negative_width_is_a_clear_config_error():
    msg = one_line({"world": {"width_m": -1.0}})
    assert msg.startswith("vehicle.world.width_m:") and "greater than 0" in msg
    msg = one_line({"world": {"width_m": 0.1}})
    assert "width_m" in msg and "body" in msg
    assert "height_m" in one_line({"world": {"height_m": 0}})
    assert "frame_rate_hz" in one_line({"camera": {"frame_rate_hz": -4}})
    assert "widht_m" in one_line({"world": {"widht_m": 2.0}}) and "width_m" in one_line({"world": {"widht_m": 2.0}})
    assert "family" in one_line({"world": {"family": "maze"}})
    assert "intrinsics" in one_line({"camera": {"intrinsics": "gopro"}})


def test_a_goal_inside_a_wall_or_outside_is_a_clear_error():
    v = make({"family": "straight-hallway"})
    with pytest.raises(ValueError, match=r"goal \[5, 1.25, 0.4\] m .*inside a wall|goal \[5, 1.25, 0.4\] m .*surface"):
        v.validate_goal(np.array([5.0, 1.25, 0.4]))
    with pytest.raises(ValueError, match=r"goal \[5, 4, 0.4\] m .*outside the world"):
        v.validate_goal(np.array([5.0, 4.0, 0.4]))
    box = make({"family": "straight-hallway", "obstacles": [{"kind": "box", "center_xy_m": [4, 0], "size_m": [1, 1, 1]}]})
    with pytest.raises(ValueError, match="inside a wall or an obstacle"):
        box.validate_goal(np.array([4.0, 0.0, 0.5]))


def test_an_unreadable_mesh_names_the_file(tmp_path):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"this is not a mesh\x00\x01")
    with pytest.raises(InputError, match="broken.ply"):
        make({"mesh_path": str(bad)})
    missing = one_line({"world": {"mesh_path": "nowhere/scan.ply"}}, tmp_path)
    assert "vehicle.world.mesh_path" in missing and "scan.ply" in missing and "not found" in missing
    wrong = tmp_path / "scan.glb"
    wrong.write_bytes(b"x")
    assert "PLY" in one_line({"world": {"mesh_path": str(wrong)}}) or ".ply" in one_line({"world": {"mesh_path": str(wrong)}})


def test_a_start_inside_an_obstacle_is_a_config_error():
    with pytest.raises(ConfigError, match="start_xy_m"):
        make({"family": "straight-hallway", "obstacles": [{"kind": "column", "center_xy_m": [0, 0], "radius_m": 0.3}]})
    with pytest.raises(ConfigError, match="curve_radius_m"):
        make({"family": "curved-hallway", "curve_radius_m": 1.0})


def test_camera_from_an_intrinsics_json_relative_to_the_config(tmp_path):
    save_intrinsics_json(WOLFWHOOP_WT05.scaled(64, 48), tmp_path / "intrinsics.json")
    p = validate_model(SimVehicle.Params, {"camera": {"intrinsics": "intrinsics.json"}}, "vehicle", tmp_path)
    assert p.camera.camera() == WOLFWHOOP_WT05.scaled(64, 48)
    assert validate_model(SimVehicle.Params, {"camera": {"intrinsics": "kinect"}}, "vehicle", tmp_path).camera.camera().fx == 525.0
