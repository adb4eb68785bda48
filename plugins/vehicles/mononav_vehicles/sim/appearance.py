"""The look of a simulated world: texture patterns, surface colours and lighting, as numbers.

:class:`Appearance` holds every constant the renderer's textures (``SurfaceTextures``) and
shading (``Renderer``) use. ``Appearance()`` is the simulator's fixed look (the values the
renderer always had, so default worlds render the same bytes); :func:`draw_appearance` draws
a different look per seed, within the ranges listed in docs/simulator.md ("Randomised
worlds"), so that a depth network trained on simulator images cannot learn one world's
textures, colours or light instead of geometry.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass, field

import numpy as np

# Texture periods are in texels of the 512-texel wrapping tile: they must divide 512 so that the
# tile stays seamless.
_PERIODS = (16, 32, 64)
_NOISE_CELLS_COARSE = (4, 8, 16)
_NOISE_CELLS_MID = (16, 32, 64)
_NOISE_CELLS_FINE = (64, 128, 256)


@dataclass(frozen=True)
class Appearance:
    """Texture, colour and light parameters of one world (defaults: the fixed look)."""

    # texture scale: metres per texel of every pattern
    texel_m: float = 0.02
    # floor: tiles of random brightness with dark grout, plus fine noise
    floor_base: float = 0.45
    floor_tile_period: int = 32
    floor_tile_amplitude: float = 0.25
    floor_noise_cells: int = 128
    floor_noise_amplitude: float = 0.18
    floor_offset: float = -0.2
    floor_grout: float = 0.25
    floor_grout_texels: int = 1
    # walls: three octaves of value noise (cells per tile, amplitude)
    wall_base: float = 0.55
    wall_noise: tuple[tuple[int, float], ...] = ((8, 0.25), (32, 0.16), (128, 0.08))
    # skirting: a dark band at the foot of walls
    skirting: bool = True
    skirting_height_m: float = 0.1
    skirting_value: float = 0.35
    # ceiling: panels with dark joints, plus noise
    ceiling_base: float = 0.85
    ceiling_panel_period: int = 32
    ceiling_joint: float = 0.25
    ceiling_joint_texels: int = 2
    ceiling_noise_cells: int = 32
    ceiling_noise_amplitude: float = 0.08
    # obstacles: checkers plus noise
    obstacle_base: float = 0.6
    obstacle_checker_texels: int = 8
    obstacle_checker_amplitude: float = 0.2
    obstacle_noise_cells: int = 64
    obstacle_noise_amplitude: float = 0.2
    # colours (RGB in [0, 1]); walls: a per-surface tint drawn around a mean
    floor_color: tuple[float, float, float] = (0.92, 0.85, 0.75)
    ceiling_color: tuple[float, float, float] = (0.95, 0.95, 0.93)
    wall_tint_mean: tuple[float, float, float] = (0.80, 0.76, 0.68)
    wall_tint_std: float = 0.07
    obstacle_color_range: tuple[float, float] = (0.15, 0.9)
    # lighting: ambient + directional (from the ceiling) + a view-facing term, dimmed with distance
    light_direction: tuple[float, float, float] = field(
        default_factory=lambda: tuple(float(v) for v in np.array([0.25, 0.35, 1.0]) / np.linalg.norm([0.25, 0.35, 1.0]))
    )
    ambient: float = 0.42
    directional: float = 0.4
    view_facing: float = 0.25
    falloff_m: float = 14.0
    exposure: float = 1.0

    def as_dict(self) -> dict:
        return asdict(self)


def _choice(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _color(rng: np.random.Generator, lo: float, hi: float, saturation: float) -> tuple[float, float, float]:
    """A colour: a gray level in [lo, hi] times a tint whose channels differ by up to ``saturation``."""
    level = rng.uniform(lo, hi)
    tint = 1.0 - saturation * rng.uniform(0, 1, 3)
    rgb = np.clip(level * tint / tint.max(), 0.05, 1.0)
    return tuple(float(c) for c in rgb)


def draw_appearance(seed: int, family: str = "") -> Appearance:
    """A random look for world seed ``seed`` of ``family`` (the same pair gives the same look;
    the family is mixed in so that the families of one seed do not share a look)."""
    rng = np.random.default_rng([int(seed), zlib.crc32(family.encode("utf-8")), 0xA99EA2])
    u = rng.uniform
    elevation = np.radians(u(35.0, 90.0))  # light from above, never grazing from below
    azimuth = u(0.0, 2 * np.pi)
    light = (np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation))
    return Appearance(
        texel_m=u(0.012, 0.035),
        floor_base=u(0.3, 0.6),
        floor_tile_period=_choice(rng, _PERIODS),
        floor_tile_amplitude=u(0.0, 0.4),
        floor_noise_cells=_choice(rng, _NOISE_CELLS_FINE),
        floor_noise_amplitude=u(0.05, 0.35),
        floor_offset=u(-0.25, 0.0),
        floor_grout=u(0.0, 0.35),
        floor_grout_texels=int(rng.integers(1, 3)),
        wall_base=u(0.35, 0.7),
        wall_noise=(
            (_choice(rng, _NOISE_CELLS_COARSE), u(0.0, 0.4)),
            (_choice(rng, _NOISE_CELLS_MID), u(0.0, 0.3)),
            (_choice(rng, _NOISE_CELLS_FINE), u(0.0, 0.2)),
        ),
        skirting=bool(rng.random() < 0.6),
        skirting_height_m=u(0.05, 0.15),
        skirting_value=u(0.1, 0.6),
        ceiling_base=u(0.6, 0.95),
        ceiling_panel_period=_choice(rng, _PERIODS),
        ceiling_joint=u(0.0, 0.35),
        ceiling_joint_texels=int(rng.integers(1, 4)),
        ceiling_noise_cells=_choice(rng, _NOISE_CELLS_MID),
        ceiling_noise_amplitude=u(0.0, 0.15),
        obstacle_base=u(0.4, 0.7),
        obstacle_checker_texels=_choice(rng, (4, 8, 16)),
        obstacle_checker_amplitude=u(0.0, 0.3),
        obstacle_noise_cells=_choice(rng, _NOISE_CELLS_MID),
        obstacle_noise_amplitude=u(0.05, 0.3),
        floor_color=_color(rng, 0.35, 1.0, 0.6),
        ceiling_color=_color(rng, 0.75, 1.0, 0.15),
        wall_tint_mean=_color(rng, 0.4, 1.0, 0.5),
        wall_tint_std=u(0.02, 0.1),
        obstacle_color_range=(u(0.05, 0.3), u(0.7, 0.95)),
        light_direction=tuple(float(v) for v in light),
        ambient=u(0.25, 0.6),
        directional=u(0.2, 0.6),
        view_facing=u(0.1, 0.4),
        falloff_m=u(8.0, 25.0),
        exposure=u(0.7, 1.3),
    )
