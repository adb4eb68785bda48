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
