"""Ground-truth z-depth of a pinhole camera from a coarse ray cast, exact on planar blocks.

For a pinhole camera, 1/z of the points of one plane is an affine function of the pixel
coordinates, and bilinear interpolation reproduces an affine function exactly. So the image is
cut into ``block_px`` x ``block_px`` blocks, only the block corners are cast, and a block whose
corners and neighbouring corners all hit the same triangle gets 1/z interpolated from its
corners: the same depth a ray cast gives, up to float32 rounding (a triangle is convex, so the
block's rays meet it inside it). Every other block (an edge, two triangles, a miss, anything in
the 3x3 blocks around it that is not that triangle) is cast pixel by pixel. Why the neighbours:
an occluder that pokes into a block between its four corners is, unless it is thinner than a
block, seen by a corner of a neighbouring block. A feature thinner than a block can fall between
all corners and be missed: SimParams uses blocks by default only in worlds without such features.

With ``block_px`` 4, a 640x480 view casts 1/16 of its rays plus its edges (a corridor view:
~20-30 % of the rays in all), which is what makes the oracle's ground truth cheaper than a
bare cast of every pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mononav_core.camera import CameraModel

from .rays import origin_and_directions

# cv2.remap interpolates with weights in steps of 1/32: a block size dividing 32 keeps them exact.
BLOCK_SIZES = (2, 4, 8, 16, 32)
_MISS = np.uint32(0xFFFFFFFF)  # Open3D's primitive id of a ray that hits nothing


@dataclass(frozen=True)
class _Layout:
    """Per camera and block size: the corner rays, the interpolation maps, each pixel's block."""

    corner_rays: np.ndarray  # (3, Nc) float32 unit rays of the block corners (may lie past the image edge)
    corner_shape: tuple[int, int]  # (rows, cols) of corners
    map_x: np.ndarray  # HxW float32: each pixel's column in corner units (u / block_px)
    map_y: np.ndarray
    pixel_rays: np.ndarray  # (3, H*W) float32 unit rays of every pixel (for the pixels cast one by one)


def supports(camera: CameraModel) -> bool:
    """Only an undistorted pinhole camera has 1/z affine in the pixel coordinates on a plane."""
    return camera.model == "pinhole"


class BlockDepth:
    """Renders z-depth of pinhole cameras through a :class:`WorldScene`-like ``cast`` function."""

    def __init__(self, block_px: int):
        if block_px not in BLOCK_SIZES:
            raise ValueError(f"block_px {block_px}: expected one of {BLOCK_SIZES}")
        self.block_px = int(block_px)
        self._layouts: dict = {}
        self.rays_cast = 0  # corner rays + pixel rays, for the benchmarks

    def _layout(self, camera: CameraModel, pixel_rays: np.ndarray) -> _Layout:
        layout = self._layouts.get(camera)
        if layout is None:
            k = self.block_px
            h, w = camera.height, camera.width
            cols = -(-(w - 1) // k) + 1  # corners at u = 0, k, 2k, ... up to >= w - 1
            rows = -(-(h - 1) // k) + 1
            v, u = np.mgrid[0:rows, 0:cols].astype(np.float64) * k
            x = (u.ravel() - camera.cx) / camera.fx
            y = (v.ravel() - camera.cy) / camera.fy
            rays = np.stack([x, y, np.ones_like(x)])
            rays /= np.linalg.norm(rays, axis=0, keepdims=True)
            pv, pu = np.mgrid[0:h, 0:w].astype(np.float32)
            layout = _Layout(
                corner_rays=np.ascontiguousarray(rays, dtype=np.float32),
                corner_shape=(rows, cols),
                map_x=pu / np.float32(k),
                map_y=pv / np.float32(k),
                pixel_rays=pixel_rays,
            )
            self._layouts[camera] = layout
        return layout

    def depth(self, camera: CameraModel, T_world_camera: np.ndarray, pixel_rays: np.ndarray, cast) -> np.ndarray:
        """HxW float32 z-depth (NaN where nothing is hit).

        ``pixel_rays``: the camera's (3, H*W) float32 unit rays; ``cast(rays (N, 6) float32)`` returns
        Open3D's ``t_hit`` and ``primitive_ids`` for rays [origin, unit direction].
        """
        lay = self._layout(camera, pixel_rays)
        k = self.block_px
        h, w = camera.height, camera.width
        T = np.asarray(T_world_camera, dtype=np.float32)
        R, o = T[:3, :3], T[:3, 3]

        t_c, prim = cast(_rays(R, o, lay.corner_rays))
        self.rays_cast += lay.corner_rays.shape[1]
        rows, cols = lay.corner_shape
        prim = prim.reshape(rows, cols)
        inv_z = (np.float32(1.0) / (t_c * lay.corner_rays[2])).reshape(rows, cols)  # 0 on a miss (t = inf)

        # A block (between corners i..i+1, j..j+1) is planar when all 4x4 corners around it
        # (its own and its neighbours', clipped at the border) hit one triangle.
        p = np.pad(prim, 1, mode="edge")
        lo = p[:-3, :-3].copy()
        hi = lo.copy()
        for di in range(4):
            for dj in range(4):
                s = p[di : di + rows - 1, dj : dj + cols - 1]
                np.minimum(lo, s, out=lo)
                np.maximum(hi, s, out=hi)
        planar = (lo == hi) & (lo != _MISS)

        inv_fine = cv2.remap(inv_z.astype(np.float32, copy=False), lay.map_x, lay.map_y, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
        with np.errstate(divide="ignore"):  # 1/0 beside a miss: such blocks are cast below
            z = np.float32(1.0) / inv_fine
        fine = np.repeat(np.repeat(~planar, k, axis=0), k, axis=1)[:h, :w]
        idx = np.flatnonzero(fine)
        if len(idx):
            rays_c = lay.pixel_rays[:, idx]
            t, _ = cast(_rays(R, o, rays_c))
            self.rays_cast += len(idx)
            z.reshape(-1)[idx] = t * rays_c[2]  # unit rays: z-depth = distance * cos(angle to the axis)
        z[~np.isfinite(z)] = np.nan
        return z


def _rays(R: np.ndarray, origin: np.ndarray, rays_camera: np.ndarray) -> np.ndarray:
    """(N, 6) float32 [origin, world direction] of (3, N) camera-frame rays."""
    return origin_and_directions(R, origin, rays_camera)[0]
