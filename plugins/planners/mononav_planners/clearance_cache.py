"""Fast, exact state validity (clearance >= c, optionally in seen space) for sampling planners.

OMPL asks about one state at a time, and a single-point map query costs far more than a point
in a batched one (a KD-tree query: ~70 us alone vs ~1 us batched). So clearances are computed
lazily on a grid, one block of nodes per batched map call, and a state is decided from its
nearest node without losing exactness:

* the clearance of a map whose unknown space is free is a (capped) distance, hence 1-Lipschitz:
  at distance r from a node with value g it lies in [g - r, g + r]. ``g - r >= c`` proves the
  state valid, ``g + r < c`` proves it invalid; only states in the band between are asked
  from the map directly;
* when unknown space counts as occupied, clearance drops to 0 in unseen space and is not
  Lipschitz there, so the bound is used only from nodes in known space, a "valid" verdict also
  asks ``map.known`` for the state itself, and nodes in unknown space fall back to a direct query;
* with an ``own_space`` (the seen-space rule of ``rrtstar``'s ``stay_in_seen``), a state must
  also lie in observed space (``map.known`` of the state itself) or in the vehicle's own space
  (:mod:`own_space`). Being known is not Lipschitz either, so it is asked per state, and only
  for states the clearance test has already accepted. A map whose ``known`` is constant on
  cubic cells says so with ``MapBackend.known_cell_m`` (the voxel maps: their voxel size);
  then each cell is asked once per query and remembered (exact: a dict lookup instead of a map call).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np


class ClearanceValidity:
    """``is_valid(q)`` for planning coordinates ``q`` (dims,), mapped to world points by ``to_world``."""

    def __init__(
        self,
        map_backend,
        min_clearance_m: float,
        lower: np.ndarray,
        spacing_m: float,
        to_world: Callable[[np.ndarray], np.ndarray],
        block: int | None = None,
        own_space=None,
        plane_height_m: float | None = None,
    ):
        self.map = map_backend
        self.c = float(min_clearance_m)
        self.lower = np.asarray(lower, dtype=np.float64)
        self._lower_list = [float(v) for v in self.lower]
        self.dims = len(self.lower)
        self.h = float(spacing_m)
        self.to_world = to_world
        self.block = block or (16 if self.dims == 2 else 8)
        self.unknown_occupied = getattr(map_backend, "unknown_policy", "free") == "occupied"
        # Under unknown: occupied, clearance is already 0 in unseen space, and the vehicle's own
        # space cannot override a clearance: the seen rule adds nothing there.
        self.own_space = None if self.unknown_occupied else own_space
        self.known_queries = 0
        # Per-cell memo of known(), when the map declares known() constant on its cells and a
        # state's world point is cheap to form (3D, or 2D states at a fixed height).
        cell = map_backend.known_cell_m
        self._known_cell = float(cell) if cell and (self.dims == 3 or plane_height_m is not None) else None
        self._plane_height = plane_height_m
        self._known_memo: dict[tuple, bool] = {}
        self._blocks: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self.direct_queries = 0
        self.nodes_computed = 0

    def clearance_ok(self, q: np.ndarray) -> np.ndarray:
        """Batched direct clearance test of (N, dims) points."""
        return np.asarray(self.map.clearance(self.to_world(q)), dtype=np.float64) >= self.c

    def seen_ok(self, q: np.ndarray, own_space: bool = True) -> np.ndarray:
        """Batched seen-space test of (N, dims) points (all True without the rule); with
        ``own_space`` False only observed space counts."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.dims)
        if self.own_space is None:
            return np.ones(len(q), dtype=bool)
        known = np.asarray(self.map.known(self.to_world(q)), dtype=bool)
        return known | self.own_space.contains(q) if own_space else known

    def valid(self, q: np.ndarray) -> np.ndarray:
        """Batched full test (clearance and the seen rule) of (N, dims) points."""
        return self.clearance_ok(q) & self.seen_ok(q)

    def _block_values(self, key: tuple) -> tuple[np.ndarray, np.ndarray]:
        found = self._blocks.get(key)
        if found is not None:
            return found
        base = np.asarray(key) * self.block
        local = np.stack(np.meshgrid(*[np.arange(self.block)] * self.dims, indexing="ij"), axis=-1).reshape(-1, self.dims)
        nodes = self.lower + (base + local) * self.h
        world = self.to_world(nodes)
        values = np.asarray(self.map.clearance(world), dtype=np.float64).reshape((self.block,) * self.dims)
        if self.unknown_occupied:
            known = np.asarray(self.map.known(world), dtype=bool).reshape((self.block,) * self.dims)
        else:
            known = np.ones((self.block,) * self.dims, dtype=bool)
        self.nodes_computed += len(nodes)
        self._blocks[key] = (values, known)
        return values, known

    def _known(self, q) -> bool:
        if self._known_cell is not None:
            v = self._known_cell
            world = (q[0], q[1], q[2] if self.dims == 3 else self._plane_height)
            key = tuple(math.floor(float(x) / v + 0.5) for x in world)  # the cell, as the maps compute it
            found = self._known_memo.get(key)
            if found is None:
                self.known_queries += 1
                found = bool(np.asarray(self.map.known(np.array([world], dtype=np.float64)), dtype=bool)[0])
                self._known_memo[key] = found
            return found
        self.known_queries += 1
        point = np.asarray(q, dtype=np.float64)[None]
        return bool(np.asarray(self.map.known(self.to_world(point)), dtype=bool)[0])

    def _seen(self, q) -> bool:
        """The seen rule for a state whose clearance is fine (the cheaper test first: a memoised
        known() when the map allows it, else the own-space test)."""
        if self.own_space is None:
            return True
        if self._known_cell is not None:
            return self._known(q) or self.own_space.contains_one(q)
        return self.own_space.contains_one(q) or self._known(q)

    def _direct(self, q: np.ndarray) -> bool:
        self.direct_queries += 1
        return bool(self.clearance_ok(q[None])[0]) and self._seen(q)

    def __call__(self, q) -> bool:
        """Validity of one state ``q`` (a sequence of dims floats). Plain Python arithmetic: this
        runs once per OMPL state check, where numpy's per-call overhead would dominate."""
        lower, h, block = self._lower_list, self.h, self.block
        index = [int(round((q[i] - lower[i]) / h)) for i in range(self.dims)]
        if min(index) < 0:  # outside the grid (not expected inside the search box)
            return self._direct(np.asarray(q, dtype=np.float64))
        key = tuple(i // block for i in index)
        values, known = self._block_values(key)
        local = tuple(i % block for i in index)
        if not known[local]:
            # Unseen around here: an unseen state is invalid (clearance 0) without a clearance query.
            if not self._known(q):
                return False
            return self._direct(np.asarray(q, dtype=np.float64))
        g = float(values[local])
        r = math.sqrt(sum((q[i] - (lower[i] + index[i] * h)) ** 2 for i in range(self.dims)))
        if g + r < self.c:
            return False
        if g - r >= self.c:
            return self._known(q) if self.unknown_occupied else self._seen(q)
        return self._direct(np.asarray(q, dtype=np.float64))
