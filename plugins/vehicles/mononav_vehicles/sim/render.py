"""Ray-cast camera images of a world: exact z-depth and procedurally textured, shaded RGB.

Every pixel is cast along its own ray of the (distorted) camera model, so the image *is*
the distorted image, with no resampling. Rays are computed once per camera and cached.
Textures are functions of the hit point's world coordinates (value noise, tiles, panels),
so they are consistent between views, which multi-view and learned estimators need.
"""

from __future__ import annotations

import time
from collections import defaultdict

import cv2
import numpy as np

from mononav_core.camera import CameraModel

from .appearance import Appearance
from .block_depth import BlockDepth, supports
from .rays import origin_and_directions
from .scene import WorldScene
from .worlds import CEILING, FLOOR, OBSTACLE, WALL

TEXEL_M = Appearance.texel_m  # of the fixed look; a randomised world draws its own
TILE_TEXELS = 512  # textures repeat every 10.24 m; each surface starts at its own random offset (a power of 2: _wrap_tile)


def _hash01(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """Deterministic pseudo-random values in [0, 1) on an integer lattice."""
    h = (ix.astype(np.int64) * 374761393 + iy.astype(np.int64) * 668265263 + salt * 2246822519) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return (h & 0xFFFF).astype(np.float32) / 65536.0


def periodic_value_noise(cells: int, salt: int, size: int = TILE_TEXELS) -> np.ndarray:
    """A size x size tile of smooth value noise with ``cells`` lattice cells per side; it wraps.

    Random lattice values, wrap-padded and upsampled with bicubic interpolation (an integer
    factor keeps the result periodic).
    """
    if size % cells:
        raise ValueError(f"noise cells {cells} must divide the tile size {size}")
    k = np.arange(cells)
    lattice = _hash01(*np.meshgrid(k, k), salt)
    pad = 2
    factor = size // cells
    big = cv2.resize(np.pad(lattice, pad, mode="wrap"), None, fx=factor, fy=factor, interpolation=cv2.INTER_CUBIC)
    out = big[pad * factor : pad * factor + size, pad * factor : pad * factor + size]
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _grid(size: int, period: int, line: int) -> np.ndarray:
    """1 on the joints of a square grid (tiles, panels) of ``period`` texels, else 0."""
    k = np.arange(size) % period
    on = (k < line // 2 + 1) | (k >= period - line // 2)
    return (on[None, :] | on[:, None]).astype(np.float32)


def _wrap_tile(x: np.ndarray) -> np.ndarray:
    """``np.mod(x, TILE_TEXELS)`` of float32 texel coordinates, in place, with the same bytes at
    ~1/40 of its cost (numpy's float mod is an fmod per element). With a power-of-two tile,
    x / 512 and floor(.) * 512 are exact and x - that is the exact remainder, or (x < 0) the
    remainder + 512 rounded once, as np.mod rounds it; a zero remainder is +0 in both."""
    q = np.floor(x * np.float32(1.0 / TILE_TEXELS))
    q *= np.float32(TILE_TEXELS)
    return np.subtract(x, q, out=x)


def _tile_ids(size: int, period: int, salt: int) -> np.ndarray:
    k = np.arange(size) // period
    X, Y = np.meshgrid(k, k)
    return _hash01(X, Y, salt)


class SurfaceTextures:
    """Albedo (RGB in [0, 1]) of hit points from material, surface and world position.

    The patterns (floor tiles, wall noise, ceiling panels, obstacle checkers) are baked once
    into wrapping tiles at ``appearance.texel_m`` (2 cm) per texel and sampled bilinearly per
    pixel. Every constant comes from ``appearance`` (sim/appearance.py); the default is the
    simulator's fixed look.
    """

    def __init__(self, style: str, seed: int, n_surfaces: int, appearance: Appearance = Appearance()):
        self.style = style
        self.appearance = a = appearance
        self.texel_m = a.texel_m
        white = style == "white-walls"
        salt = int(seed) % 1_000_003
        n = TILE_TEXELS
        rng = np.random.default_rng([seed, 0x7E47])
        contrast = 0.35 if white else 1.0
        # The expressions keep the fixed look's order of float operations (default worlds: same bytes).
        floor = a.floor_base + contrast * (
            a.floor_tile_amplitude * _tile_ids(n, a.floor_tile_period, salt + 1)
            + a.floor_noise_amplitude * periodic_value_noise(a.floor_noise_cells, salt + 2)
            + a.floor_offset
        )
        floor -= a.floor_grout * contrast * _grid(n, a.floor_tile_period, a.floor_grout_texels)
        if white:
            wall = 0.9 + 0.015 * periodic_value_noise(8, salt + 3)
        else:
            wall = a.wall_base
            for octave, (cells, amplitude) in enumerate(a.wall_noise):
                wall = wall + amplitude * periodic_value_noise(cells, salt + 3 + octave)
        ceiling = a.ceiling_base - (0.03 if white else a.ceiling_joint) * _grid(n, a.ceiling_panel_period, a.ceiling_joint_texels)
        if not white:
            ceiling = ceiling + a.ceiling_noise_amplitude * periodic_value_noise(a.ceiling_noise_cells, salt + 6)
        k = a.obstacle_checker_texels
        checker = ((np.arange(n)[:, None] // k + np.arange(n)[None, :] // k) % 2).astype(np.float32)
        obstacle = a.obstacle_base + a.obstacle_checker_amplitude * checker + a.obstacle_noise_amplitude * periodic_value_noise(a.obstacle_noise_cells, salt + 7)
        # One atlas of the four tiles, each with a 1-texel wrapped border so that bilinear
        # sampling never blends two materials: a single cv2.remap textures the whole image.
        padded = [np.pad(np.asarray(t, np.float32), 1, mode="wrap") for t in (floor, wall, ceiling, obstacle)]
        self.atlas = np.ascontiguousarray(np.hstack(padded))
        m = max(n_surfaces, 1)
        self.n_surfaces = m
        self.offset_texels = rng.uniform(0, n, (m, 2)).astype(np.float32)
        wall_tint = np.clip(rng.normal(list(a.wall_tint_mean), a.wall_tint_std, (m, 3)), 0.3, 1.0)
        if white:
            wall_tint[:] = 0.97
        colors = np.empty((4, m, 3), np.float32)
        colors[FLOOR] = a.floor_color
        colors[WALL] = wall_tint
        colors[CEILING] = a.ceiling_color
        colors[OBSTACLE] = rng.uniform(*a.obstacle_color_range, (m, 3))
        self.colors = colors.reshape(-1, 3)

    def primitive_tables(self, material: np.ndarray, surface: np.ndarray, normals: np.ndarray) -> dict:
        """Per-triangle constants of the texturing, so that per pixel only a gather is left.

        ``u_is_x``/``v_is_z``: which world axes span the triangle's texture plane (the two
        across its dominant normal direction); ``base_u``/``base_v``: its atlas offsets
        (material tile + the surface's random start); ``color``: RGB tint; ``skirting``: walls
        get a dark band at their foot (0.1 m, unless the appearance has none).
        """
        surface = surface % self.n_surfaces
        n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        vertical = np.abs(n[:, 2]) < 0.7
        # Vertical faces of floor/ceiling slabs (and of scanned meshes) look like walls.
        mat = np.where(vertical & (material != OBSTACLE), WALL, material).astype(np.int64)
        off = self.offset_texels[surface]
        return {
            "u_is_x": ~vertical | (np.abs(n[:, 0]) < np.abs(n[:, 1])),
            "v_is_z": vertical,
            "base_u": (off[:, 0]).astype(np.float32),
            "tile_u": (mat * (TILE_TEXELS + 2) + 1).astype(np.float32),
            "base_v": (off[:, 1]).astype(np.float32),
            "color": self.colors[mat * self.n_surfaces + surface].astype(np.float32),
            "skirting": (mat == WALL) & self.appearance.skirting,
        }

    def sample(self, tables: dict, prim: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(N,) gray texture value at hit points ``p`` (3, N: rows x, y, z, each contiguous) on
        triangles ``prim``."""
        px, py, pz = p
        count = len(prim)
        inv = np.float32(1.0 / self.texel_m)
        u = np.where(tables["u_is_x"][prim], px, py) * inv + tables["base_u"][prim]
        v = np.where(tables["v_is_z"][prim], pz, py) * inv + tables["base_v"][prim]
        u = _wrap_tile(u) + tables["tile_u"][prim]
        v = _wrap_tile(v) + np.float32(1.0)
        w = 1024
        rows = -(-count // w)
        pad = rows * w - count
        # cv2.remap limits map sizes to < 32767 per side: lay the points out in rows.
        if pad:
            u, v = np.pad(u, (0, pad)), np.pad(v, (0, pad))
        g = cv2.remap(self.atlas, u.reshape(rows, w), v.reshape(rows, w), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        g = g.ravel()[:count]
        skirting = tables["skirting"][prim] & (pz < self.appearance.skirting_height_m)
        g[skirting] = self.appearance.skirting_value
        return g


class Renderer:
    """Renders depth and RGB of a :class:`WorldScene` for any camera at any pose."""

    def __init__(self, scene: WorldScene, texture_style: str = "textured", seed: int = 0, depth_block_px: int = 1,
                 appearance: Appearance = Appearance()):
        self.scene = scene
        # depth_block_px > 1: pinhole depth from a cast of block corners, exact on planar blocks
        self._blocks = BlockDepth(depth_block_px) if depth_block_px > 1 else None
        world = scene.world
        self.material = world.material
        self.surface = world.surface_id
        self.appearance = appearance
        self.textures = SurfaceTextures(texture_style, seed, int(world.surface_id.max()) + 1, appearance)
        v = world.vertices_m.astype(np.float64)
        f = world.triangles
        normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        self.tables = self.textures.primitive_tables(world.material, world.surface_id, normals)
        unit = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        # Light from the ceiling, for each side of each triangle (which side the camera sees
        # is decided per pixel).
        light = np.asarray(appearance.light_direction, dtype=np.float64)
        light = light / np.linalg.norm(light)
        self.sun_front = np.clip(unit @ light, 0, 1).astype(np.float32)
        self.sun_back = np.clip(-unit @ light, 0, 1).astype(np.float32)
        self._gain = 255.0 * appearance.exposure
        self._inv_falloff_m = 1.0 / appearance.falloff_m
        self._rays: dict[CameraModel, np.ndarray] = {}
        self.timing_s: dict[str, float] = defaultdict(float)
        self.rays_cast = 0

    def rays_of(self, camera: CameraModel) -> np.ndarray:
        """(3, H*W) float32 unit rays of the camera (optical frame), cached per camera.

        Stored transposed: R @ rays (3x3 by 3xN) is ~40x faster in numpy than rays @ R.T.
        """
        rays = self._rays.get(camera)
        if rays is None:
            rays = np.ascontiguousarray(camera.ray_directions().reshape(-1, 3).T, dtype=np.float32)
            self._rays[camera] = rays
        return rays

    def _cast(self, camera, T_world_camera, full: bool):
        t0 = time.perf_counter()
        rays_c = self.rays_of(camera)
        T = np.asarray(T_world_camera, dtype=np.float32)
        buf, dirs = origin_and_directions(T[:3, :3], T[:3, 3], rays_c)  # dirs (3, N) kept for shading
        out = self.scene.cast(buf) if full else {"t_hit": self.scene.cast_depth(buf)}
        out["directions"] = dirs
        self.rays_cast += rays_c.shape[1]
        self.timing_s["raycast"] += time.perf_counter() - t0
        return rays_c, buf, out

    def depth(self, camera: CameraModel, T_world_camera: np.ndarray) -> np.ndarray:
        """HxW float32 z-depth (m) seen by ``camera`` at ``T_world_camera``; NaN where nothing is hit."""
        if self._blocks is not None and supports(camera):
            t0 = time.perf_counter()
            before = self._blocks.rays_cast
            z = self._blocks.depth(camera, T_world_camera, self.rays_of(camera), self.scene.cast_depth_ids)
            self.rays_cast += self._blocks.rays_cast - before
            self.timing_s["raycast"] += time.perf_counter() - t0
            return z
        rays_c, _, out = self._cast(camera, T_world_camera, full=False)
        z = out["t_hit"] * rays_c[2]  # unit rays: z-depth = distance * cos(angle to the axis)
        z[~np.isfinite(z)] = np.nan
        return z.reshape(camera.shape).astype(np.float32, copy=False)

    def render(self, camera: CameraModel, T_world_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(HxWx3 uint8 RGB, HxW float32 z-depth) of ``camera`` at ``T_world_camera``."""
        rays_c, buf, out = self._cast(camera, T_world_camera, full=True)
        t0 = time.perf_counter()
        t = out["t_hit"]
        depth = t * rays_c[2]
        hit = np.isfinite(t)
        everywhere = bool(hit.all())
        rgb = None if everywhere else np.zeros((len(t), 3), np.float32)  # closed worlds: no fill, no copy
        if not everywhere:
            depth[~hit] = np.nan
        if hit.any():
            sel = slice(None) if everywhere else hit  # skip the gathers in closed worlds
            d = buf[sel, 3:]
            th = t[sel]
            # Hit points as (3, N) rows: the same products as (N, 3), without strided passes.
            p = out["directions"][:, sel] * th
            p += buf[0, :3, None]
            prim = out["primitive_ids"][sel].astype(np.intp)
            cos_view = np.einsum("ij,ij->i", out["primitive_normals"][sel], d)
            sun = np.where(cos_view < 0, self.sun_front[prim], self.sun_back[prim])
            a = self.appearance
            light = a.ambient + a.directional * sun + a.view_facing * np.abs(cos_view)
            light *= self._gain / (1.0 + (th * self._inv_falloff_m) ** 2)  # dimmer far away, a depth cue of real corridors
            light *= self.textures.sample(self.tables, prim, p)
            shaded = np.take(self.tables["color"], prim, axis=0)  # a row gather, faster than [prim]
            shaded *= light[:, None]
            if everywhere:
                rgb = shaded
            else:
                rgb[sel] = shaded
        # convertScaleAbs rounds and saturates to uint8 in one pass (values are never negative)
        image = cv2.convertScaleAbs(rgb.reshape(camera.height, camera.width, 3))
        self.timing_s["shade"] += time.perf_counter() - t0
        return image, depth.reshape(camera.shape).astype(np.float32, copy=False)

    def render_resized(self, camera: CameraModel, render_camera: CameraModel, T_world_camera) -> tuple[np.ndarray, np.ndarray]:
        """Render at ``render_camera`` (a scaled copy of ``camera``) and resize to ``camera``."""
        if render_camera == camera:
            return self.render(camera, T_world_camera)
        image, depth = self.render(render_camera, T_world_camera)
        t0 = time.perf_counter()
        image = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_LINEAR)
        depth = cv2.resize(depth, (camera.width, camera.height), interpolation=cv2.INTER_NEAREST)
        self.timing_s["shade"] += time.perf_counter() - t0
        return image, depth
