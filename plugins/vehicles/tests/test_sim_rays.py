"""sim/rays.py: the blocked rotation gives the bytes of one ``R @ rays`` product."""

import numpy as np
import pytest

from mononav_vehicles.sim.rays import _COLUMNS, origin_and_directions, rotate


@pytest.mark.parametrize("n", [1, 2, _COLUMNS - 1, _COLUMNS, _COLUMNS + 1, _COLUMNS + 2, 2 * _COLUMNS + 1, 30608, 76800,
                               307200, 3 * _COLUMNS + 7])
def test_rotate_is_the_same_product(n):
    rng = np.random.default_rng(n)
    R = rng.standard_normal((3, 3)).astype(np.float32)
    rays = rng.standard_normal((3, n)).astype(np.float32)
    got = rotate(R, rays)
    assert got.shape == (3, n) and got.dtype == np.float32
    assert np.array_equal(got.view(np.uint32), (R @ rays).view(np.uint32))


def test_origin_and_directions_layout():
    rng = np.random.default_rng(1)
    R = rng.standard_normal((3, 3)).astype(np.float32)
    rays = rng.standard_normal((3, 40000)).astype(np.float32)
    origin = np.array([1.0, -2.0, 0.5], np.float32)
    buf, dirs = origin_and_directions(R, origin, rays)
    assert buf.shape == (40000, 6) and buf.flags.c_contiguous
    assert np.array_equal(buf[:, :3], np.broadcast_to(origin, (40000, 3)))
    assert np.array_equal(buf[:, 3:], (R @ rays).T) and np.array_equal(dirs, R @ rays)


def test_rotate_random_widths_and_strided_rays():
    rng = np.random.default_rng(7)
    for n in rng.integers(_COLUMNS + 1, 6 * _COLUMNS, 40):
        R = rng.standard_normal((3, 3)).astype(np.float32)
        rays = rng.standard_normal((3, 2 * n)).astype(np.float32)[:, ::2]  # not contiguous
        assert np.array_equal(rotate(R, rays).view(np.uint32), (R @ rays).view(np.uint32)), n


@pytest.mark.parametrize("n", [0, 1, 5, 30608])
def test_origin_and_directions_sizes(n):
    rng = np.random.default_rng(n)
    R = rng.standard_normal((3, 3)).astype(np.float32)
    rays = rng.standard_normal((3, n)).astype(np.float32)
    buf, _ = origin_and_directions(R, np.float32([0.25, 3.0, -1.0]), rays)
    want = np.empty((n, 6), np.float32)
    want[:, :3] = [0.25, 3.0, -1.0]
    want[:, 3:] = (R @ rays).T
    assert buf.shape == (n, 6) and buf.dtype == np.float32 and np.array_equal(buf, want)
