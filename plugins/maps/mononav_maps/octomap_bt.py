"""OctoMap's binary tree format (``.bt``, what octovis and the ROS octomap tools read), written
from a set of known cells with numpy.

The format, as OctoMap's sources define it (``AbstractOccupancyOcTree::writeBinaryConst`` and
``OccupancyOcTreeBase::writeBinaryNode``): a text header ::

    # Octomap OcTree binary file
    id OcTree
    size <number of nodes, root included>
    res <resolution>
    data

then the tree depth first (pre-order) from the root: each node with children is two bytes, two
bits per child ``i`` at bits ``2i, 2i+1`` (children 0-3 in the first byte, 4-7 in the second):
``00`` unknown (no child), ``10`` (bit 2i set) a free leaf, ``01`` (bit 2i+1 set) an occupied
leaf, ``11`` a child with children, whose own two bytes follow, in child order. Child ``i``
of a node at depth ``d`` holds the keys whose bit ``15 - d`` is ``i & 1`` in x, ``i >> 1 & 1``
in y and ``i >> 2 & 1`` in z. The tree has 16 levels; OctoMap's key of the point ``p`` is
``floor(p / res) + 32768``, so cell ``[k, k + 1) * res`` has key ``k + 32768``.

The grid offset: OctoMap's cells have their corners on multiples of the resolution, this
package's their centres (``blockstore``), so the file's cell of key ``k + 32768`` is our cell
``k``, drawn half a voxel further along each axis by an OctoMap viewer. A reader who wants our
coordinates subtracts ``res / 2``: :func:`bt_cell_centres` does.

Eight sibling leaves of the same state are merged into their parent, as OctoMap's ``prune``
does before it writes (a reader gets the same cell states either way; the file is smaller).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_core.atomic import write_bytes_atomic

HEADER = "# Octomap OcTree binary file"
TREE_DEPTH = 16
KEY_OFFSET = 1 << (TREE_DEPTH - 1)
FREE, OCCUPIED, INNER = 1, 2, 3  # the 2-bit child codes (bit 2i = 1, bit 2i+1 = 2)
_ALL_FREE = sum(FREE << (2 * i) for i in range(8))
_ALL_OCCUPIED = sum(OCCUPIED << (2 * i) for i in range(8))


def _prefix_key(p: np.ndarray) -> np.ndarray:
    return (p[:, 0] << 32) | (p[:, 1] << 16) | p[:, 2]


def _morton(prefix: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Position of each node in pre-order: its key bits interleaved (x lowest), path from the root."""
    full = prefix << (TREE_DEPTH - depth)[:, None]
    out = np.zeros(len(prefix), dtype=np.int64)
    for b in range(TREE_DEPTH):
        for axis in range(3):
            out |= ((full[:, axis] >> b) & 1) << (3 * b + axis)
    return out


def encode_bt(cells: np.ndarray, occupied: np.ndarray, resolution_m: float) -> bytes:
    """The ``.bt`` bytes of a map whose known cells are ``cells`` (N, 3) (our cell indices),
    ``occupied`` (N,) telling which of them are occupied (the rest are free)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    occupied = np.asarray(occupied, dtype=bool).reshape(-1)
    if len(cells) != len(occupied):
        raise ValueError(f"encode_bt: {len(cells)} cells but {len(occupied)} occupancy flags")
    keys = cells + KEY_OFFSET
    if len(keys) and (keys.min() < 0 or keys.max() >= 2 * KEY_OFFSET):
        raise ValueError(
            f"encode_bt: cells beyond OctoMap's 16-level key range (|cell| < {KEY_OFFSET}, "
            f"{KEY_OFFSET * resolution_m:.0f} m at {resolution_m} m voxels)")
    prefix, code = keys, np.where(occupied, OCCUPIED, FREE).astype(np.int64)
    inner_prefix, inner_depth, inner_word = [], [], []
    n_nodes = 1  # the root
    for depth in range(TREE_DEPTH, 0, -1):  # the nodes at ``depth`` -> their parents at depth - 1
        if not len(prefix):
            break
        parent = prefix >> 1
        child = (prefix[:, 0] & 1) | ((prefix[:, 1] & 1) << 1) | ((prefix[:, 2] & 1) << 2)
        pkeys, inverse = np.unique(_prefix_key(parent), return_inverse=True)
        inverse = inverse.reshape(-1)
        word = np.zeros(len(pkeys), dtype=np.int64)
        np.add.at(word, inverse, code << (2 * child))  # children are distinct, so + is |
        first = np.zeros(len(pkeys), dtype=np.int64)
        first[inverse] = np.arange(len(inverse))
        pprefix = parent[first]
        merge = ((word == _ALL_FREE) | (word == _ALL_OCCUPIED)) & (depth > 1)  # never merge into the root
        keep = ~merge
        # The children of kept parents stay nodes of the tree (counted); merged ones vanish.
        n_nodes += int(np.count_nonzero(keep[inverse]))
        inner_prefix.append(pprefix[keep])
        inner_depth.append(np.full(int(keep.sum()), depth - 1, dtype=np.int64))
        inner_word.append(word[keep])
        prefix = pprefix
        code = np.where(merge, np.where(word == _ALL_FREE, FREE, OCCUPIED), INNER)
    lines = [HEADER, "# written by mononav_maps.octomap_bt (cell k of the map is OctoMap key k + 32768)",
             "id OcTree", f"size {n_nodes if len(cells) else 0}", f"res {float(resolution_m)!r}", "data", ""]
    head = "\n".join(lines).encode("ascii")
    if not len(cells):
        return head
    P = np.concatenate(inner_prefix)
    D = np.concatenate(inner_depth)
    W = np.concatenate(inner_word)
    order = np.lexsort((D, _morton(P, D)))
    W = W[order]
    data = np.empty(2 * len(W), dtype=np.uint8)
    data[0::2] = W & 0xFF
    data[1::2] = W >> 8
    return head + data.tobytes()


def write_bt(path, cells: np.ndarray, occupied: np.ndarray, resolution_m: float) -> Path:
    """Write :func:`encode_bt` to ``path`` atomically (a temporary file, then a rename)."""
    # The shared atomic path removes the temporary file when the write fails (a full disk).
    return write_bytes_atomic(Path(path), encode_bt(cells, occupied, resolution_m))


def decode_bt(data: bytes):
    """(resolution, leaves): the leaves of a ``.bt`` as (key lo (M, 3) int64, size in cells (M,),
    occupied (M,) bool). For tests and tools; OctoMap itself is the reference reader."""
    lines, pos = [], 0
    while True:
        end = data.index(b"\n", pos)
        line = data[pos:end].decode("ascii").strip()
        pos = end + 1
        if line == "data":
            break
        lines.append(line)
    if not lines or not lines[0].startswith(HEADER):
        raise ValueError("not an OctoMap binary tree: the first line must be " + repr(HEADER))
    fields = dict(l.split(None, 1) for l in lines[1:] if l and not l.startswith("#"))
    if fields.get("id") != "OcTree":
        raise ValueError(f"expected id OcTree, got {fields.get('id')!r}")
    res, size = float(fields["res"]), int(fields["size"])
    lo, sizes, occ = [], [], []
    cursor = [pos]

    def node(key, depth):
        a, b = data[cursor[0]], data[cursor[0] + 1]
        cursor[0] += 2
        word = a | (b << 8)
        half = 1 << (TREE_DEPTH - depth - 1)
        for i in range(8):
            c = (word >> (2 * i)) & 3
            if not c:
                continue
            k = (key[0] + (i & 1) * half, key[1] + ((i >> 1) & 1) * half, key[2] + ((i >> 2) & 1) * half)
            if c == INNER:
                node(k, depth + 1)
            else:
                lo.append(k); sizes.append(half); occ.append(c == OCCUPIED)

    if size:
        node((0, 0, 0), 0)
    return res, (np.array(lo, dtype=np.int64).reshape(-1, 3), np.array(sizes, dtype=np.int64), np.array(occ, dtype=bool))


def bt_cell_centres(key_lo: np.ndarray, resolution_m: float) -> np.ndarray:
    """World centres, in this package's grid, of the unit cells with OctoMap keys ``key_lo``."""
    return (np.asarray(key_lo, dtype=np.float64) - KEY_OFFSET) * resolution_m
