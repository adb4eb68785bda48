"""Camera rays turned into world directions, one OpenBLAS thread at a time.

``R @ rays`` (3x3 by 3xN float32) is a tiny product, but past ~29k columns OpenBLAS splits it
across its threads: on a busy 2-core machine waking and spinning them cost 1-8 ms per frame for
0.1 ms of arithmetic. Products of column blocks below that size stay on the calling thread and
give the same bytes (each output element is the same kernel's sum over 3 terms; tested). The
blocks are of nearly equal width, never one column: numpy computes a single column as a
matrix-vector product, whose rounding differs.
"""

from __future__ import annotations

import cv2
import numpy as np

# OpenBLAS computes gemm on one thread while M*N*K <= 65536 * 4 (its default threshold).
_COLUMNS = 16384


def rotate(R: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """(3, N) float32 ``R @ rays`` for a 3x3 float32 ``R``, in blocks of columns."""
    n = rays.shape[1]
    if n <= _COLUMNS:
        return R @ rays
    out = np.empty((3, n), np.float32)
    edges = np.linspace(0, n, -(-n // _COLUMNS) + 1).astype(int)  # widths >= _COLUMNS / 2
    for a, b in zip(edges[:-1], edges[1:]):
        np.matmul(R, rays[:, a:b], out=out[:, a:b])
    return out


def origin_and_directions(R: np.ndarray, origin: np.ndarray, rays_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) float32 [origin, world direction] rays of (3, N) camera-frame rays, and the (3, N)
    world directions themselves (contiguous rows, for shading)."""
    dirs = rotate(R, rays_camera)
    n = dirs.shape[1]
    if n == 0:
        return np.empty((0, 6), np.float32), dirs
    # cv2.merge interleaves the six rows in one SIMD pass, 4x faster than numpy's strided copies.
    origin = np.asarray(origin, np.float32)
    columns = [np.full(n, origin[i], np.float32) for i in range(3)] + [dirs[0], dirs[1], dirs[2]]
    return cv2.merge(columns).reshape(n, 6), dirs
