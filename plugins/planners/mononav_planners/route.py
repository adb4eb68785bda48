"""A route through observed free space: Dijkstra on a coarse 2-D grid at the flight height.

Cells are free when the map has observed them (``map.known``, or the vehicle's own space: the
camera never sees beneath or beside the vehicle) and their centre keeps the clearance c from the
occupied cells near the flight height, measured in the plane on the grid (a distance transform
of those cells rasterised to the grid: one pass for the whole box). The cells come from the map's
:mod:`planar_obstacles` cache (the voxel maps: only the box's columns, recomputed
only where the map's change log says obstacles changed, so the cost does not grow with the map)
or, for maps without a change log or a box of more than ``MAX_CACHED_COLUMNS`` map columns, from
``map.occupied_points()``; both give the same array. From
the vehicle's cell the search finds every free cell it can reach; the target is the goal when it
is reached (or, when a goal lies within c of an obstacle, the reached cell nearest to it if that
lies within ``goal_radius_m``: a run ends within ``run.goal_tolerance_m`` of its goal),
otherwise the reached *frontier* cell (a free cell with an unobserved neighbour)
nearest to the goal (unless even that one lies more than ``frontier_slack_m`` farther from the
goal than the reached cell nearest to it: a dead end's frontiers lie behind the vehicle),
otherwise the reached cell nearest to it. A second search from the target
gives a cost-to-go over all reached cells; cells it does not reach take the value of their
nearest reached cell plus the distance to it (plus a penalty when they are unobserved), so the
local search can score any end point.

The grid is bounded to a box around the vehicle and the goal (coarsened past ``max_cells``); a
replan costs one batched ``known`` query, the box's obstacle columns, two distance transforms and
two Dijkstra searches on the grid: all bounded by the box (``max_cells``), none by the map's size.
The grid moves with the vehicle (its corner is ``min(start, goal) - margin``), so the transforms
and searches are redone on it each route replan (a few ms on 20000 cells) rather than repaired: the
route is then the same as before the cache, cell for cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .planar_obstacles import PlanarObstacles, cache_for

# Above this many map columns in the route's box (a goal tens of metres away diagonally) the box's
# tiles would cost more than one scan of occupied_points(): the route reads the map the old way.
MAX_CACHED_COLUMNS = 2_000_000

# 8-connected neighbourhood: (di, dj) and the step length in cells.
_STEPS = [(1, 0, 1.0), (0, 1, 1.0), (1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0))]


@dataclass(frozen=True)
class Route:
    """The route and the cost-to-go field on the grid ``lower_xy_m + cell_m * (i, j)``.

    ``kind``: 'goal' (the goal cell is reached), 'frontier' or 'nearest' (see the module doc).
    ``route_xy_m`` (N, 2): cell centres from the vehicle's cell to the target.
    ``value_m`` (nx, ny): cost-to-go to the target, finite everywhere.
    """

    lower_xy_m: np.ndarray
    cell_m: float
    free: np.ndarray
    known: np.ndarray
    reached: np.ndarray
    value_m: np.ndarray
    target_xy_m: np.ndarray
    kind: str
    route_xy_m: np.ndarray

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.route_xy_m, axis=0), axis=1).sum()) if len(self.route_xy_m) > 1 else 0.0

    def cost_to_go(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2) points -> (N,) min over the 4 surrounding cell centres q of value(q) + |p - q|
        (points outside the grid: the nearest border cell plus the distance to it)."""
        p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        nx, ny = self.value_m.shape
        g = (p - self.lower_xy_m) / self.cell_m
        base = np.floor(g).astype(np.int64)
        best = np.full(len(p), np.inf)
        for di in (0, 1):
            for dj in (0, 1):
                i = np.clip(base[:, 0] + di, 0, nx - 1)
                j = np.clip(base[:, 1] + dj, 0, ny - 1)
                centre = self.lower_xy_m + self.cell_m * np.stack([i, j], axis=1)
                best = np.minimum(best, self.value_m[i, j] + np.linalg.norm(p - centre, axis=1))
        return best

    def carrot_xy_m(self, xy_m: np.ndarray, lookahead_m: float) -> np.ndarray:
        """(N, 2) points -> (N, 2) the route point ``lookahead_m`` past the route point closest to each."""
        pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        r = self.route_xy_m
        if len(r) > 2:  # every third cell is dense enough for a look-ahead of a metre or more
            r = np.concatenate([r[:-1:3], r[-1:]])
        if len(r) < 2:
            return np.repeat(self.target_xy_m[None], len(pts), axis=0)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r, axis=0), axis=1))])
        closest = np.argmin(np.linalg.norm(pts[:, None, :] - r[None], axis=2), axis=1)
        want = np.minimum(s[closest] + lookahead_m, s[-1])
        x = np.interp(want, s, r[:, 0])
        y = np.interp(want, s, r[:, 1])
        return np.stack([x, y], axis=1)


def planar_clearance(occupied_world_m: np.ndarray, lower_xy_m: np.ndarray, cell_m: float, shape, height_m: float,
                     reach_m: float) -> np.ndarray:
    """(nx, ny) distance from each cell centre to the nearest occupied cell whose height is within
    ``reach_m`` of ``height_m``, measured in the plane (never more than the 3-D distance to it;
    cells whose 3-D distance exceeds ``reach_m`` cannot matter for a clearance of ``reach_m``).
    Obstacles are rasterised to the grid, so a distance may be off by half a cell diagonal."""
    occ = np.asarray(occupied_world_m, dtype=np.float64).reshape(-1, 3)
    occ = occ[np.abs(occ[:, 2] - height_m) <= reach_m]
    return _distance_to_blocked(_rasterised(occ[:, :2], lower_xy_m, cell_m, shape), cell_m)


def _rasterised(xy_m: np.ndarray, lower_xy_m: np.ndarray, cell_m: float, shape) -> np.ndarray:
    """(nx, ny) True at the grid cells the points round to (points outside the grid are left out)."""
    blocked = np.zeros(shape, dtype=bool)
    if len(xy_m):
        idx = np.rint((xy_m - lower_xy_m) / cell_m).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
        blocked[idx[inside, 0], idx[inside, 1]] = True
    return blocked


def _distance_to_blocked(blocked: np.ndarray, cell_m: float) -> np.ndarray:
    if not blocked.any():
        return np.full(blocked.shape, np.inf)
    return ndimage.distance_transform_edt(~blocked) * cell_m


def planar_clearance_cached(cache: PlanarObstacles, map_backend, lower_xy_m: np.ndarray, cell_m: float, shape,
                            height_m: float, reach_m: float) -> np.ndarray:
    """:func:`planar_clearance` of ``map_backend.occupied_points()``, from the map's
    :class:`PlanarObstacles` (only the columns of the box, brought up to date where the map
    changed): the same cells, the same floating point, so the same array."""
    v = cache.voxel_size_m
    lower = np.asarray(lower_xy_m, dtype=np.float64)
    # Columns whose centre can round into the grid (a cell wider each way; the exact test follows).
    lo = np.floor((lower - cell_m) / v).astype(np.int64)
    hi = np.ceil((lower + np.asarray(shape) * cell_m) / v).astype(np.int64)
    if int(np.prod(hi - lo + 1)) > MAX_CACHED_COLUMNS:  # a huge box (a far goal): the scan is cheaper
        return planar_clearance(map_backend.occupied_points(), lower, cell_m, shape, height_m, reach_m)
    columns = cache.columns(map_backend, lo, hi, cache.z_mask(height_m, reach_m))
    return _distance_to_blocked(_rasterised(columns.astype(np.float64) * v, lower, cell_m, shape), cell_m)


def _disk_cells(xy_m: np.ndarray, radius_m: float, lower_xy_m: np.ndarray, cell_m: float, shape) -> np.ndarray:
    """(nx, ny) True within ``radius_m`` of the polyline ``xy_m`` (densified to half a cell)."""
    pts = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    if len(pts) > 1:
        dense = [pts[:1]]
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / (0.5 * cell_m))))
            dense.append(a + (np.arange(1, n + 1) / n)[:, None] * (b - a))
        pts = np.concatenate(dense)
    mark = np.zeros(shape, dtype=bool)
    idx = np.rint((pts - lower_xy_m) / cell_m).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
    mark[idx[inside, 0], idx[inside, 1]] = True
    if radius_m <= 0 or not mark.any():
        return mark
    return ndimage.distance_transform_edt(~mark) * cell_m <= radius_m


def _grid_graph(free: np.ndarray, cell_m: float):
    nx, ny = free.shape
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for di, dj, length in _STEPS:
        a = free[max(0, -di): nx - max(0, di), max(0, -dj): ny - max(0, dj)]
        b = free[max(0, di): nx + min(0, di) or None, max(0, dj): ny + min(0, dj) or None]
        both = a & b
        ia = index[max(0, -di): nx - max(0, di), max(0, -dj): ny - max(0, dj)][both]
        ib = index[max(0, di): nx + min(0, di) or None, max(0, dj): ny + min(0, dj) or None][both]
        rows += [ia, ib]
        cols += [ib, ia]
        weights += [np.full(len(ia), length * cell_m)] * 2
    n = nx * ny
    if not rows:
        return coo_matrix((n, n)).tocsr()
    return coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def plan_route(
    map_backend,
    start_xy_m: np.ndarray,
    goal_xy_m: np.ndarray,
    height_m: float,
    min_clearance_m: float,
    cell_m: float = 0.25,
    margin_m: float = 2.0,
    max_cells: int = 20000,
    unseen_penalty_m: float = 1.0,
    own_space_xy_m: Optional[np.ndarray] = None,
    own_radius_m: float = 0.25,
    frontier_slack_m: float = 1.0,
    goal_radius_m: float = 0.0,
    full_scan: bool = False,
) -> Optional[Route]:
    """The route from ``start_xy_m`` toward ``goal_xy_m``; None when no free cell lies within two
    cells of the start (the start itself is inside the margin or unobserved).

    ``own_space_xy_m`` (N, 2): the start and the flown path; cells within ``own_radius_m`` of
    it count as observed. ``goal_radius_m``: when the goal's own cell is not reached (it may lie
    within c of an obstacle), the reached cell nearest the goal counts as the goal if it lies this
    close to it. ``full_scan``: read the obstacles from ``map.occupied_points()`` even where the
    map keeps a :class:`PlanarObstacles` cache (the way before it; the same route, for benchmarks
    and tests)."""
    start = np.asarray(start_xy_m, dtype=np.float64)[:2]
    goal = np.asarray(goal_xy_m, dtype=np.float64)[:2]
    lower = np.minimum(start, goal) - margin_m
    upper = np.maximum(start, goal) + margin_m
    shape = np.floor((upper - lower) / cell_m).astype(np.int64) + 1
    if shape.prod() > max_cells:  # coarsen rather than crop: the goal stays inside the box
        cell_m *= float(np.sqrt(shape.prod() / max_cells))
        shape = np.floor((upper - lower) / cell_m).astype(np.int64) + 1
    nx, ny = int(shape[0]), int(shape[1])
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    centres = lower + cell_m * np.stack([ii.ravel(), jj.ravel()], axis=1)
    points = np.column_stack([centres, np.full(len(centres), height_m)])
    known = np.asarray(map_backend.known(points), dtype=bool).reshape(nx, ny)
    if own_space_xy_m is not None and len(own_space_xy_m):
        known |= _disk_cells(own_space_xy_m, own_radius_m, lower, cell_m, (nx, ny))
    cache = None if full_scan else cache_for(map_backend)
    if cache is None:
        clearance = planar_clearance(map_backend.occupied_points(), lower, cell_m, (nx, ny), height_m, min_clearance_m)
    else:
        clearance = planar_clearance_cached(cache, map_backend, lower, cell_m, (nx, ny), height_m, min_clearance_m)
    # Lenient by half a cell diagonal: the route is guidance (the local search checks exactly),
    # and a passage only just wide enough must not vanish between cell centres.
    free = known & (clearance >= min_clearance_m - 0.5 * np.sqrt(2.0) * cell_m)

    # Start node: the free cell nearest the start within two cells.
    d_start = np.linalg.norm(centres - start, axis=1).reshape(nx, ny)
    near = free & (d_start <= 2.0 * cell_m * np.sqrt(2.0))
    if not np.any(near):
        return None
    s = int(np.argmin(np.where(near, d_start, np.inf)))
    graph = _grid_graph(free, cell_m)
    from_start = dijkstra(graph, indices=s).reshape(nx, ny)
    reached = np.isfinite(from_start)

    d_goal = np.linalg.norm(centres - goal, axis=1).reshape(nx, ny)
    g_cell = np.unravel_index(int(np.argmin(d_goal)), (nx, ny))
    reached_d_goal = np.where(reached, d_goal, np.inf)
    nearest_reached = np.unravel_index(int(np.argmin(reached_d_goal)), (nx, ny))  # g_cell when that is reached
    nearest = float(reached_d_goal[nearest_reached])
    if nearest <= max(goal_radius_m, cell_m):
        target, kind = nearest_reached, "goal"
    else:
        unseen_neighbour = ndimage.binary_dilation(~known, structure=np.ones((3, 3), dtype=bool), border_value=0)
        frontier = reached & unseen_neighbour
        # A frontier is worth exploring only toward the goal: one much farther from the goal than
        # the reachable point nearest to it leads away (a dead end's frontiers are behind the vehicle).
        useful = frontier & (d_goal <= nearest + frontier_slack_m)
        pool, kind = (useful, "frontier") if np.any(useful) else (reached, "nearest")
        target = np.unravel_index(int(np.argmin(np.where(pool, d_goal, np.inf))), (nx, ny))
    t = int(np.ravel_multi_index(target, (nx, ny)))
    to_target, predecessors = dijkstra(graph, indices=t, return_predecessors=True)
    to_target = to_target.reshape(nx, ny)
    value = to_target.copy()
    finite = np.isfinite(value)
    # Cells the search does not reach: their nearest reached cell's value plus the way there.
    dist_cells, (ni, nj) = ndimage.distance_transform_edt(~finite, return_indices=True)
    value = np.where(finite, value, value[ni, nj] + dist_cells * cell_m + np.where(known, 0.0, unseen_penalty_m))

    # The route: follow the predecessors from the start node to the target.
    chain = [s]
    while chain[-1] != t and predecessors[chain[-1]] >= 0 and len(chain) <= nx * ny:
        chain.append(int(predecessors[chain[-1]]))
    route_xy = centres[np.array(chain)]
    target_xy = goal.copy() if kind == "goal" and target == g_cell else centres[t].copy()
    return Route(lower, float(cell_m), free, known, reached, value, target_xy, kind, route_xy)
