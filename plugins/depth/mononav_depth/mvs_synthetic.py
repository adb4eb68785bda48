"""Analytic test scenes for the multi-view stereo estimator: textured planes through a pinhole.

Each pixel's ray is intersected with every plane (ray-plane intersection), the nearest hit
wins, and the hit point's in-plane coordinates are looked up in a procedural texture. The
result is an exact image and an exact z-depth, so tests and benchmarks know the truth
without a simulator. Used by ``plugins/depth/tests/test_multiview_*.py`` and
``bench/bench_multiview.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from mononav_core.camera import PinholeCamera


def _hash_lattice(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Deterministic pseudo-random value in [0, 1) per integer lattice point (integer hashing)."""
    h = (ix.astype(np.int64) * 73856093) ^ (iy.astype(np.int64) * 19349663) ^ (seed * 83492791)
    h = h & 0xFFFFFFFF
    h = ((h >> 16) ^ h) * 0x45D9F3B & 0xFFFFFFFF
    h = ((h >> 16) ^ h) * 0x45D9F3B & 0xFFFFFFFF
    h = (h >> 16) ^ h
    return (h & 0xFFFF).astype(np.float64) / 65536.0


def value_noise(u_m: np.ndarray, v_m: np.ndarray, cell_m: float, seed: int, octaves: int = 3) -> np.ndarray:
    """Smooth aperiodic noise in [0, 1] over plane coordinates (bilinear lattice, several octaves)."""
    total = np.zeros_like(u_m, dtype=np.float64)
    weight_sum = 0.0
    for octave in range(octaves):
        scale = cell_m / (2.0**octave)
        x, y = u_m / scale, v_m / scale
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = x - x0, y - y0
        # Smoothstep weights: continuous derivative, no grid-aligned creases.
        fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
        s = seed * 7 + octave
        v00 = _hash_lattice(x0, y0, s)
        v10 = _hash_lattice(x0 + 1, y0, s)
        v01 = _hash_lattice(x0, y0 + 1, s)
        v11 = _hash_lattice(x0 + 1, y0 + 1, s)
        val = (v00 * (1 - fx) + v10 * fx) * (1 - fy) + (v01 * (1 - fx) + v11 * fx) * fy
        w = 0.5**octave
        total += w * val
        weight_sum += w
    return total / weight_sum


@dataclass(frozen=True)
class TexturedPlane:
    """An infinite plane ``normal . p = offset_m`` (world frame) with a procedural texture.

    ``axis_u``: an in-plane direction for the texture coordinates (the other is normal x u).
    ``contrast``: 0 gives a uniform (textureless) plane of brightness ``mean``.
    ``flat_box_uv_m``: optional (u0, v0, u1, v1) rectangle of the plane painted uniform ``mean``.
    """

    normal: tuple[float, float, float]
    offset_m: float
    axis_u: tuple[float, float, float]
    cell_m: float = 0.06
    contrast: float = 0.8
    mean: float = 0.5
    seed: int = 0
    flat_box_uv_m: Optional[tuple[float, float, float, float]] = None


def render(
    camera: PinholeCamera,
    T_world_camera: np.ndarray,
    planes: Sequence[TexturedPlane],
    brightness_gain: float = 1.0,
    brightness_offset: float = 0.0,
    supersample: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 image and float32 z-depth (NaN where no plane is hit) of the planes.

    ``brightness_gain``/``brightness_offset`` change the exposure of this view (tests of the
    brightness-tolerant cost). ``supersample`` averages s x s rays per pixel (anti-aliasing).
    """
    s = int(supersample)
    h, w = camera.shape
    offsets = (np.arange(s) + 0.5) / s - 0.5
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    R = T_world_camera[:3, :3]
    origin = T_world_camera[:3, 3]
    gray_acc = np.zeros((h, w))
    for dv in offsets:
        for du in offsets:
            x = (u + du - camera.cx) / camera.fx
            y = (v + dv - camera.cy) / camera.fy
            rays_cam = np.stack([x, y, np.ones_like(x)], axis=-1)  # z = 1: the hit's t is its z-depth
            rays_world = rays_cam @ R.T
            best_t = np.full((h, w), np.inf)
            gray = np.zeros((h, w))
            for plane in planes:
                n = np.asarray(plane.normal, dtype=np.float64)
                n = n / np.linalg.norm(n)
                denom = rays_world @ n
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (plane.offset_m - origin @ n) / denom
                hit = np.isfinite(t) & (t > 1e-6) & (t < best_t)
                if not hit.any():
                    continue
                p = origin + rays_world * t[..., None]
                au = np.asarray(plane.axis_u, dtype=np.float64)
                au = au - n * (au @ n)
                au = au / np.linalg.norm(au)
                av = np.cross(n, au)
                pu, pv = p @ au, p @ av
                tex = plane.mean + plane.contrast * (value_noise(pu, pv, plane.cell_m, plane.seed) - 0.5)
                if plane.flat_box_uv_m is not None:
                    u0, v0, u1, v1 = plane.flat_box_uv_m
                    flat = (pu >= u0) & (pu <= u1) & (pv >= v0) & (pv <= v1)
                    tex = np.where(flat, plane.mean, tex)
                gray = np.where(hit, tex, gray)
                best_t = np.where(hit, t, best_t)
            gray_acc += gray
    gray = gray_acc / (s * s) * brightness_gain + brightness_offset
    img = np.clip(np.round(gray * 255.0), 0, 255).astype(np.uint8)
    # Depth is the exact value at the pixel centre (the supersamples only anti-alias the image).
    depth = _centre_depth(camera, T_world_camera, planes)
    depth = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    return np.repeat(img[..., None], 3, axis=2), depth


def _centre_depth(camera: PinholeCamera, T_world_camera: np.ndarray, planes: Sequence[TexturedPlane]) -> np.ndarray:
    h, w = camera.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays_cam = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones((h, w))], axis=-1)
    rays_world = rays_cam @ T_world_camera[:3, :3].T
    origin = T_world_camera[:3, 3]
    best_t = np.full((h, w), np.inf)
    for plane in planes:
        n = np.asarray(plane.normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane.offset_m - origin @ n) / (rays_world @ n)
        hit = np.isfinite(t) & (t > 1e-6) & (t < best_t)
        best_t = np.where(hit, t, best_t)
    return best_t


def hallway_planes(width_m: float = 2.0, height_m: float = 2.4, end_m: float = 12.0, contrast: float = 0.8) -> list[TexturedPlane]:
    """A straight hallway along world +x (z up): floor z=0, ceiling, walls at y = +-width/2, an end wall."""
    half = width_m / 2.0
    return [
        TexturedPlane((0, 0, 1), 0.0, (1, 0, 0), cell_m=0.08, contrast=contrast, mean=0.45, seed=1),
        TexturedPlane((0, 0, 1), height_m, (1, 0, 0), cell_m=0.10, contrast=contrast, mean=0.6, seed=2),
        TexturedPlane((0, 1, 0), half, (1, 0, 0), cell_m=0.07, contrast=contrast, mean=0.5, seed=3),
        TexturedPlane((0, 1, 0), -half, (1, 0, 0), cell_m=0.07, contrast=contrast, mean=0.55, seed=4),
        TexturedPlane((1, 0, 0), end_m, (0, 1, 0), cell_m=0.09, contrast=contrast, mean=0.5, seed=5),
    ]
