"""Map files under faults (issue 14, D19): a save that fails leaves no corrupt file under the
map's name; a damaged file is one line naming it, whatever the damage."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, EYE_Z, camera_pose, wall_depth
from mononav_core.types import DepthImage
from mononav_maps.npzfile import save_npz
from mononav_maps.occupancy import OccupancyMap
from mononav_maps.tsdf import TSDFMap


def built(cls):
    m = cls(cls.Params(block_count=600)) if cls is TSDFMap else cls(cls.Params())
    depth = DepthImage(wall_depth(CAMERA, camera_pose(0, 0, EYE_Z, 0), 2.0), CAMERA)
    for _ in range(4):
        m.integrate(depth, camera_pose(0, 0, EYE_Z, 0))
    return m


@pytest.mark.parametrize("cls, what", [(TSDFMap, "a tsdf map"), (OccupancyMap, "an occupancy map")])
@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "not_npz_zip"])
def test_damaged_map_file_is_one_line(tmp_path, cls, what, damage):
    path = built(cls).save(tmp_path / "map.npz")
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("readme.txt", "hello")
    with pytest.raises(ValueError) as info:
        cls.load(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: not {what} file (") and "\n" not in msg


def test_a_failed_save_keeps_the_previous_file(tmp_path):
    path = save_npz(tmp_path / "map.npz", {"format": np.array("x"), "a": np.arange(5)})
    before = path.read_bytes()

    class Exploding:
        def __array__(self, *args, **kwargs):
            raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        save_npz(path, {"format": np.array("x"), "a": np.arange(10), "b": Exploding()})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.npz"]  # no temporary left behind


# -- issue 24: the 300 s open-hall run evicted at the block cap and no summary said so -----------
def _far_walls(cls, cap, views):
    """``views`` walls 1 m ahead of cameras 30 m apart (a whole number of blocks: disjoint, alike), in a map of ``cap`` blocks."""
    m = cls(cls.Params(block_count=cap, on_full="evict") if cls is TSDFMap
            else cls.Params(max_blocks=cap, on_full="evict", ray_stride_px=4))
    depth = DepthImage(wall_depth(CAMERA, camera_pose(0, 0, EYE_Z, 0), 1.0), CAMERA)
    for k in range(views):
        for _ in range(4):
            m.integrate(depth, camera_pose(30.0 * k, 0, EYE_Z, 0))
    return m.stats()


@pytest.mark.parametrize("cls, blocks", [(TSDFMap, "active_blocks"), (OccupancyMap, "blocks")])
def test_blocks_evicted_at_the_cap_are_counted_in_the_stats(cls, blocks):
    per_view = _far_walls(cls, 600, 1)[blocks]
    assert _far_walls(cls, 600, 3)[blocks] == 3 * per_view  # the views share no block
    assert _far_walls(cls, 600, 3)["evicted_blocks"] == 0
    cap = per_view + per_view // 2
    stats = _far_walls(cls, cap, 4)
    # Every block made is either still held or was evicted; none is made twice (disjoint views).
    assert stats[blocks] == cap
    assert stats["evicted_blocks"] == 4 * per_view - cap
