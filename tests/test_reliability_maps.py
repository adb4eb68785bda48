"""Map files under faults (issue 14, D19): a save that fails leaves no corrupt file under the
map's name; a damaged file is one line naming it, whatever the damage."""

from __future__ import annotations

import json
import os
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


# -- 24 N5: Open3D says True after RPly failed mid-file on a full disk ---------------------------
def test_a_torn_ply_that_open3d_calls_written_is_an_artifact_error_not_a_file(tmp_path, registry, monkeypatch):
    from core_helpers import write_toy_config
    from mononav_core.config import load_config
    from mononav_core.open3d_loader import import_open3d
    from mononav_core.outcomes import run_exit_status
    from mononav_core.runner import execute_run

    o3d = import_open3d()
    real_write = o3d.t.io.write_point_cloud

    def torn_write(path, pcd, *args, **kwargs):  # as on a full disk: half the file, and "success"
        assert real_write(path, pcd, *args, **kwargs)
        with open(path, "r+b") as f:
            f.truncate(os.path.getsize(path) * 2 // 3)
        return True

    monkeypatch.setattr(o3d.t.io, "write_point_cloud", torn_write)
    config = write_toy_config(tmp_path, map={"type": "tsdf", "block_count": 600, "color": False},
                              run={"goal_m": [11, 0, 0.5], "max_time_s": 10})
    summary, _ = execute_run(load_config(config, registry), registry, tmp_path / "run", load_installed_hooks=False)
    out = tmp_path / "run"
    assert "map_surface.ply" in summary["artifact_errors"]["ply"] and "torn" in summary["artifact_errors"]["ply"]
    assert not (out / "map_surface.ply").exists() and not list(out.glob(".*.tmp*"))  # no torn file, no temporary
    assert (out / "map_occupied.ply").exists()  # the writes before it stay, whole
    saved = json.loads((out / "summary.json").read_text())
    assert saved["artifact_errors"] == summary["artifact_errors"]
    assert run_exit_status(summary)[0] == 1  # not exit 0
