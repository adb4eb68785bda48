"""The RGB render's layout optimisations ((3, N) hit points, row gathers, no zero fill in closed
worlds) give the bytes of the straightforward formula they replaced, with and without misses."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mononav_core.geometry import pose_2d
from mononav_core.interfaces import Context
from mononav_vehicles.sim import SimVehicle
from mononav_vehicles.sim import render as R


def reference_sample(textures, tables, prim, p):
    count = len(p)
    inv = np.float32(1.0 / R.TEXEL_M)
    u = np.where(tables["u_is_x"][prim], p[:, 0], p[:, 1]) * inv + tables["base_u"][prim]
    v = np.where(tables["v_is_z"][prim], p[:, 2], p[:, 1]) * inv + tables["base_v"][prim]
    u = np.mod(u, np.float32(R.TILE_TEXELS), out=u) + tables["tile_u"][prim]
    v = np.mod(v, np.float32(R.TILE_TEXELS), out=v) + np.float32(1.0)
    w = 1024
    rows = -(-count // w)
    pad = rows * w - count
    if pad:
        u, v = np.pad(u, (0, pad)), np.pad(v, (0, pad))
    g = cv2.remap(textures.atlas, u.reshape(rows, w), v.reshape(rows, w), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    g = g.ravel()[:count]
    g[tables["skirting"][prim] & (p[:, 2] < 0.1)] = 0.35
    return g


def reference_render(r, camera, T_world_camera):
    """Renderer.render as first written: (N, 3) hit points, masked assignment into zeros."""
    rays_c = r.rays_of(camera)
    T = np.asarray(T_world_camera, dtype=np.float32)
    buf = np.empty((rays_c.shape[1], 6), np.float32)
    buf[:, :3] = T[:3, 3]
    buf[:, 3:] = (T[:3, :3] @ rays_c).T
    out = r.scene.cast(buf)
    t = out["t_hit"]
    depth = t * rays_c[2]
    hit = np.isfinite(t)
    everywhere = bool(hit.all())
    rgb = np.zeros((len(t), 3), np.float32)
    if not everywhere:
        depth[~hit] = np.nan
    if hit.any():
        sel = slice(None) if everywhere else hit
        d = buf[sel, 3:]
        th = t[sel]
        p = d * th[:, None]
        p += buf[0, :3]
        prim = out["primitive_ids"][sel].astype(np.intp)
        cos_view = np.einsum("ij,ij->i", out["primitive_normals"][sel], d)
        sun = np.where(cos_view < 0, r.sun_front[prim], r.sun_back[prim])
        light = 0.42 + 0.4 * sun + 0.25 * np.abs(cos_view)
        light *= 255.0 / (1.0 + (th * (1.0 / 14.0)) ** 2)
        light *= reference_sample(r.textures, r.tables, prim, p)
        rgb[sel] = r.tables["color"][prim] * light[:, None]
    image = cv2.convertScaleAbs(rgb.reshape(camera.height, camera.width, 3))
    return image, depth.reshape(camera.shape).astype(np.float32, copy=False)


@pytest.mark.parametrize("world", [{"family": "t-intersection", "random_obstacles": 3},
                                   {"family": "open-hall-columns", "texture": "white-walls"}])
def test_render_gives_the_reference_bytes(world):
    v = SimVehicle(SimVehicle.Params.model_validate({"world": world}), Context(seed=2))
    sx, sy = v.world.start_xy_m
    yaw0 = v.world.start_yaw_rad
    x_min = float(v.world.vertices_m[:, 0].min())
    poses = [pose_2d(sx + 1.0, sy, h, yaw0 + dyaw) for h, dyaw in ((0.4, 0.0), (0.9, 0.6), (0.2, -0.9))]
    poses += [pose_2d(x_min - 1.5, sy, 1.0, yaw) for yaw in (np.pi, 0.3)]  # outside: rays escape
    misses = 0
    for T_world_body in poses:
        T = T_world_body @ v.T_body_camera
        for camera in (v._render_camera, v.camera):
            image, depth = v.renderer.render(camera, T)
            ref_image, ref_depth = reference_render(v.renderer, camera, T)
            np.testing.assert_array_equal(image, ref_image)
            np.testing.assert_array_equal(depth, ref_depth)
            misses += int(np.isnan(depth).sum())
    assert misses > 0


def test_wrap_tile_is_np_mod():
    rng = np.random.default_rng(3)
    edges = np.array([0.0, -0.0, 512, -512, 1024, -1e-30, 1e-30, 511.99997, -511.99997, -1e-6, 1e7, -1e7], np.float32)
    for x in (edges, rng.uniform(-2e4, 2e4, 200_000).astype(np.float32), (rng.standard_normal(200_000) * 1e-4).astype(np.float32),
              np.arange(-2**16, 2**16, dtype=np.float32) / np.float32(64)):
        want = np.mod(x, np.float32(R.TILE_TEXELS))
        assert np.array_equal(R._wrap_tile(x.copy()).view(np.uint32), want.view(np.uint32))
