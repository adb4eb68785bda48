"""Randomised worlds (``vehicle.world.appearance``): off by default with the fixed look's bytes;
on, every world seed draws its own look and shape, the same one every time, within the stated
ranges, and every randomised world can still be flown from its start."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import Context
from mononav_vehicles.sim import SimVehicle
from mononav_vehicles.sim import render as R
from mononav_vehicles.sim.appearance import Appearance, draw_appearance
from mononav_vehicles.sim.params import WORLD_FAMILIES, SimParams, WorldParams
from mononav_vehicles.sim.worlds import (CEILING, FLOOR, OBSTACLE, RANDOM_HEIGHT_M, RANDOM_WIDTH_M, WALL,
                                         build_world, randomized_shape)

CAMERA = PinholeCamera(width=96, height=72, fx=60.0, fy=60.0, cx=47.5, cy=35.5)


def vehicle(world: dict, seed: int = 0) -> SimVehicle:
    return SimVehicle(SimParams.model_validate({"world": world}), Context(seed=seed))


def image_at(v: SimVehicle, x=1.0, y=0.1, z=0.7, yaw=0.2) -> np.ndarray:
    return v.renderer.render(CAMERA, pose_2d(x, y, z, yaw) @ v.T_body_camera)[0]


def reference_textures(style: str, seed: int, n_surfaces: int):
    """The fixed look's texture atlas and colours, as SurfaceTextures computed them before the
    appearance parameters existed (its literal constants)."""
    white = style == "white-walls"
    salt = int(seed) % 1_000_003
    n = R.TILE_TEXELS
    rng = np.random.default_rng([seed, 0x7E47])
    contrast = 0.35 if white else 1.0
    floor = 0.45 + contrast * (0.25 * R._tile_ids(n, 32, salt + 1) + 0.18 * R.periodic_value_noise(128, salt + 2) - 0.2)
    floor -= 0.25 * contrast * R._grid(n, 32, 1)
    if white:
        wall = 0.9 + 0.015 * R.periodic_value_noise(8, salt + 3)
    else:
        wall = (0.55 + 0.25 * R.periodic_value_noise(8, salt + 3) + 0.16 * R.periodic_value_noise(32, salt + 4)
                + 0.08 * R.periodic_value_noise(128, salt + 5))
    ceiling = 0.85 - (0.03 if white else 0.25) * R._grid(n, 32, 2)
    if not white:
        ceiling = ceiling + 0.08 * R.periodic_value_noise(32, salt + 6)
    checker = ((np.arange(n)[:, None] // 8 + np.arange(n)[None, :] // 8) % 2).astype(np.float32)
    obstacle = 0.6 + 0.2 * checker + 0.2 * R.periodic_value_noise(64, salt + 7)
    atlas = np.hstack([np.pad(np.asarray(t, np.float32), 1, mode="wrap") for t in (floor, wall, ceiling, obstacle)])
    m = max(n_surfaces, 1)
    rng.uniform(0, n, (m, 2))
    wall_tint = np.clip(rng.normal([0.80, 0.76, 0.68], 0.07, (m, 3)), 0.3, 1.0)
    if white:
        wall_tint[:] = 0.97
    colors = np.empty((4, m, 3), np.float32)
    colors[FLOOR] = (0.92, 0.85, 0.75)
    colors[WALL] = wall_tint
    colors[CEILING] = (0.95, 0.95, 0.93)
    colors[OBSTACLE] = rng.uniform(0.15, 0.9, (m, 3))
    return atlas, colors.reshape(-1, 3)


@pytest.mark.parametrize("style", ["textured", "white-walls"])
def test_default_textures_are_the_fixed_look(style):
    textures = R.SurfaceTextures(style, 7, 12)
    atlas, colors = reference_textures(style, 7, 12)
    assert textures.atlas.tobytes() == atlas.tobytes()
    assert textures.colors.tobytes() == colors.tobytes()


def test_randomize_off_is_the_default_world_byte_for_byte():
    world = {"family": "t-intersection", "random_obstacles": 3}
    plain = vehicle(world, seed=4)
    off = vehicle({**world, "appearance": {"randomize": False, "seed": 99}}, seed=4)
    assert plain.appearance == Appearance() == off.appearance
    assert plain.world.vertices_m.tobytes() == off.world.vertices_m.tobytes()
    assert image_at(plain).tobytes() == image_at(off).tobytes()
    assert SimParams().world.appearance.randomize is False


def test_randomised_worlds_differ_and_repeat_per_seed():
    world = {"family": "straight-hallway", "appearance": {"randomize": True}}
    a, a_again, b = vehicle(world, 1), vehicle(world, 1), vehicle(world, 2)
    assert a.appearance == a_again.appearance != b.appearance
    assert image_at(a).tobytes() == image_at(a_again).tobytes()
    assert a.world.vertices_m.tobytes() == a_again.world.vertices_m.tobytes()
    assert np.mean(np.abs(image_at(a).astype(int) - image_at(b).astype(int))) > 10
    assert a.world.vertices_m.shape != b.world.vertices_m.shape or not np.array_equal(a.world.vertices_m, b.world.vertices_m)
    fixed = vehicle({"family": "straight-hallway"}, 1)
    assert np.mean(np.abs(image_at(a).astype(int) - image_at(fixed).astype(int))) > 10


def test_appearance_seed_overrides_the_world_seed_and_families_differ():
    same = [vehicle({"family": "dead-end", "appearance": {"randomize": True, "seed": 5}}, s).appearance for s in (0, 3)]
    assert same[0] == same[1] == draw_appearance(5, "dead-end")
    assert draw_appearance(5, "dead-end") != draw_appearance(5, "left-turn")


def test_shapes_off_keeps_the_config_geometry():
    world = {"family": "left-turn", "width_m": 2.2, "appearance": {"randomize": True, "shapes": False}}
    randomised_look = vehicle(world, 3)
    plain = vehicle({"family": "left-turn", "width_m": 2.2}, 3)
    assert randomised_look.world.vertices_m.tobytes() == plain.world.vertices_m.tobytes()
    assert randomised_look.appearance != Appearance()


def test_drawn_shapes_stay_in_the_stated_ranges():
    for seed in range(60):
        for family in ("t-intersection", "open-hall-columns"):
            p = randomized_shape(WorldParams(family=family), seed)
            assert RANDOM_WIDTH_M[0] <= p.width_m <= RANDOM_WIDTH_M[1]
            assert RANDOM_HEIGHT_M[0] <= p.height_m <= RANDOM_HEIGHT_M[1]
            for door in p.obstacles:
                assert door.kind == "door-frame"
                assert door.opening_width_m >= p.obstacle_passage_m  # as navigable as the family
                assert (p.width_m - door.opening_width_m) / 2 >= 0.15 and door.depth_m >= 0.1
                assert door.opening_height_m <= p.height_m - 0.15
            if family == "open-hall-columns":
                assert not p.obstacles


def test_drawn_appearance_stays_in_range():
    for seed in range(100):
        a = draw_appearance(seed, "straight-hallway")
        assert 0.012 <= a.texel_m <= 0.035 and 0.7 <= a.exposure <= 1.3 and 0.25 <= a.ambient <= 0.6
        assert a.light_direction[2] >= np.sin(np.radians(35)) - 1e-9  # from above
        assert all(512 % k == 0 for k in (a.floor_tile_period, a.ceiling_panel_period, a.floor_noise_cells))
        assert all(512 % cells == 0 for cells, _ in a.wall_noise)
        assert all(0 < c <= 1 for c in (*a.floor_color, *a.ceiling_color, *a.wall_tint_mean))


@pytest.mark.parametrize("family", WORLD_FAMILIES)
def test_every_randomised_world_builds_with_a_free_start(family):
    for seed in range(6):
        v = vehicle({"family": family, "appearance": {"randomize": True}}, seed)  # raises when the start is not free
        image = image_at(v, x=0.0, y=0.0, z=0.5, yaw=v.world.start_yaw_rad)
        assert image.std() > 3  # a textured view, not a flat fill
        assert v.params.resolved_ground_truth_block_px() == 4  # no drawn feature thinner than 0.1 m
        if family != "dead-end":  # the dead end's goal is sealed off on purpose
            v.validate_goal(v.default_goal_world_m)


def test_no_drawn_obstacle_covers_the_goal():
    # seed 1025 once drew a box onto the straight hallway's goal; obstacles now keep 0.5 m from it
    for seed in range(1000, 1040):
        v = vehicle({"family": "straight-hallway", "appearance": {"randomize": True}}, seed)
        v.validate_goal(v.default_goal_world_m)


def test_randomised_door_frames_and_obstacles_are_built():
    seen_doors = seen_obstacles = False
    plain_surfaces = int(build_world(WorldParams(family="straight-hallway"), 0).surface_id.max()) + 1
    for seed in range(20):
        p = WorldParams(family="straight-hallway", appearance={"randomize": True})
        doors = randomized_shape(p, seed).obstacles
        world = build_world(p, seed)
        surfaces = int(world.surface_id.max()) + 1
        obstacles = len(np.unique(world.surface_id[world.material == OBSTACLE]))
        assert surfaces >= plain_surfaces + 2 * len(doors) + obstacles  # two posts (and a lintel) per door
        seen_doors |= bool(doors)
        seen_obstacles |= obstacles > 0
    assert seen_doors and seen_obstacles
