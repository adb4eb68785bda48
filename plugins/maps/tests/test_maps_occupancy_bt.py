"""OctoMap ``.bt`` export of the occupancy map: read back by OctoMap itself (pyoctomap, the peer
extra) and by the package's own decoder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mononav_core.testing.maps import CAMERA, EYE_Z, box_room_depth, camera_pose
from mononav_core.types import DepthImage
from mononav_maps.blockstore import pack
from mononav_maps.octomap_bt import HEADER, KEY_OFFSET, decode_bt, encode_bt
from mononav_maps.occupancy import OccupancyMap


def _room_map(voxel_size_m: float = 0.05):
    m = OccupancyMap(OccupancyMap.Params(ray_stride_px=2, voxel_size_m=voxel_size_m))
    for k in range(6):
        T = camera_pose(0.2 * k, -0.1 * k, EYE_Z, k * np.pi / 3)
        m.integrate(DepthImage(box_room_depth(CAMERA, T), CAMERA), T)
    return m


def _expand(lo, size, occ):
    """Unit cells (keys) of the decoded leaves."""
    cells, states = [], []
    for k, s, o in zip(lo, size, occ):
        r = np.arange(s)
        block = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3) + k
        cells.append(block)
        states.append(np.full(len(block), o))
    return np.concatenate(cells), np.concatenate(states)


def test_decoder_reads_back_every_known_cell_and_merges_uniform_octants(tmp_path):
    m = _room_map(0.1)  # the decoder is plain Python: a coarser map keeps the test short
    cells, occupied = m.known_cell_states()
    assert occupied.sum() > 100 and (~occupied).sum() > 5_000
    path = m.export_bt(tmp_path / "room.bt")
    data = path.read_bytes()
    assert data.startswith(HEADER.encode() + b"\n")
    res, (lo, size, occ) = decode_bt(data)
    assert res == m.voxel_size_m
    assert size.max() > 1  # free space was merged into bigger leaves, as OctoMap prunes
    keys, states = _expand(lo, size, occ)
    a, b = pack(cells), pack(keys - KEY_OFFSET)
    ia, ib = np.argsort(a), np.argsort(b)
    np.testing.assert_array_equal(a[ia], b[ib])  # the same cells, each once
    np.testing.assert_array_equal(occupied[ia], states[ib])  # in the same states


def test_empty_map_and_out_of_range_cells():
    res, (lo, size, occ) = decode_bt(encode_bt(np.zeros((0, 3)), np.zeros(0, bool), 0.05))
    assert res == 0.05 and len(lo) == 0
    with pytest.raises(ValueError, match="key range"):
        encode_bt(np.array([[KEY_OFFSET, 0, 0]]), np.array([True]), 0.05)


def test_octomap_reads_the_bt_with_the_same_cell_states(tmp_path):
    pyoctomap = pytest.importorskip("pyoctomap", reason="pyoctomap (the maps plugin's peer extra) is not installed")
    m = _room_map()
    path = m.export_bt(tmp_path / "room.bt")
    tree = pyoctomap.OcTree(0.1)
    assert tree.readBinary(str(path)), "OctoMap refused the file"
    assert tree.getResolution() == pytest.approx(m.voxel_size_m)
    cells, occupied = m.known_cell_states()
    v = m.voxel_size_m
    # OctoMap's cell of key k + 32768 spans [k, k + 1) * res: probe its centre.
    wrong = 0
    for c, o in zip(cells, occupied):
        node = tree.search((c + 0.5) * v)
        wrong += node is None or bool(tree.isNodeOccupied(node)) != bool(o)
    assert wrong == 0
    leaves = sum(1 for _ in tree.begin_leafs())
    assert leaves == tree.getNumLeafNodes() and leaves < len(cells)
    # Cells the map never saw are unknown to OctoMap too.
    rng = np.random.default_rng(0)
    probes = rng.integers(-200, 200, size=(500, 3))
    unseen = ~np.isin(probes @ [1 << 20, 1 << 10, 1], cells @ [1 << 20, 1 << 10, 1])
    assert unseen.sum() > 400
    assert all(tree.search((c + 0.5) * v) is None for c in probes[unseen])


def test_a_run_with_the_occupancy_map_saves_map_bt(tmp_path):
    from mononav_core.config import load_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    repo = Path(__file__).resolve().parents[3]
    registry = PluginRegistry()
    config = load_config(repo / "configs" / "default.yaml", registry,
                         ["map={type: occupancy}", "run.max_time_s=2", "run.warm_start_plans=1"])
    summary, run = execute_run(config, registry, tmp_path / "run")
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["artifacts"]["map_formats"] == [str(tmp_path / "run" / "map.bt")]
    resolution, (keys, sizes, occupied) = decode_bt((tmp_path / "run" / "map.bt").read_bytes())
    assert resolution == pytest.approx(config.components["map"].params.voxel_size_m)
    # The file holds exactly the run's map: every known cell, occupied ones as occupied leaves.
    cells, cell_occupied = run.components.map.known_cell_states()
    assert int(np.sum(sizes[occupied] ** 3)) == int(cell_occupied.sum()) > 0
    assert int(np.sum(sizes ** 3)) == len(cells)
