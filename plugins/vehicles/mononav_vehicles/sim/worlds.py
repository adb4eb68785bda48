"""Indoor worlds as triangle meshes: seeded procedural families and mesh files.

World frame: z up, floor at z = 0, the start at the origin heading +x (unless the config says
otherwise). Every surface is a closed box (or a closed cylinder) with outward-facing triangles,
so "inside a solid" is well defined. Each triangle carries a material (floor, wall, ceiling,
obstacle) and a surface id, which the renderer uses to texture it.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Optional

import numpy as np

from mononav_core.errors import InputError

from .params import BoxObstacle, ColumnObstacle, DoorFrameObstacle, WorldParams

FLOOR, WALL, CEILING, OBSTACLE = 0, 1, 2, 3
WALL_THICKNESS_M = 0.1
BACK_SPACE_M = 1.5  # room behind the start, so the first frames see a corridor, not a wall
DEFAULT_LENGTH_M = {
    "straight-hallway": 16.0,
    "t-intersection": 8.75,  # crossing centre at x = 10 m with the 2.5 m width: the paper's goal (10, 5)
    "left-turn": 8.75,
    "right-turn": 8.75,
    "curved-hallway": 2.0,  # straight lead-in before the curve
    "open-hall-columns": 0.0,
    "dead-end": 8.0,
}

# Box corner signs and outward-wound triangles (counter-clockwise seen from outside).
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) / 2.0
_BOX_TRIANGLES = np.array(
    [
        [0, 1, 3], [0, 3, 2],  # x-
        [4, 6, 7], [4, 7, 5],  # x+
        [0, 4, 5], [0, 5, 1],  # y-
        [2, 3, 7], [2, 7, 6],  # y+
        [0, 2, 6], [0, 6, 4],  # z-
        [1, 5, 7], [1, 7, 3],  # z+
    ],
    dtype=np.int64,
)


@dataclass(frozen=True)
class World:
    """A world mesh with per-triangle materials, a start pose and a default goal."""

    name: str
    vertices_m: np.ndarray  # (N, 3) float32 world coordinates
    triangles: np.ndarray  # (M, 3) int32 vertex indices
    material: np.ndarray  # (M,) uint8: FLOOR, WALL, CEILING, OBSTACLE
    surface_id: np.ndarray  # (M,) int32, one id per box / surface, for texture variation
    start_xy_m: tuple[float, float]
    start_yaw_rad: float
    default_goal_xy_m: Optional[tuple[float, float]]
    closed_solids: bool  # True when every part is a closed, outward-wound solid

    @property
    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)


class _Builder:
    """Accumulates closed solids into one mesh."""

    def __init__(self):
        self.vertices: list[np.ndarray] = []
        self.triangles: list[np.ndarray] = []
        self.material: list[np.ndarray] = []
        self.surface: list[np.ndarray] = []
        self._count = 0
        self._next_id = 0

    def _add(self, vertices, triangles, material):
        self.triangles.append(triangles + self._count)
        self.vertices.append(vertices)
        self.material.append(np.full(len(triangles), material, np.uint8))
        self.surface.append(np.full(len(triangles), self._next_id, np.int32))
        self._count += len(vertices)
        self._next_id += 1

    def box(self, center, size, yaw_rad=0.0, material=WALL):
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        v = (_CORNERS * np.asarray(size, float)) @ R.T + np.asarray(center, float)
        self._add(v, _BOX_TRIANGLES, material)

    def wall(self, p0, p1, height, material=WALL, thickness=WALL_THICKNESS_M, bottom=0.0):
        """A vertical slab along the segment p0 -> p1 (xy), extended by its thickness at both ends."""
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        d = p1 - p0
        length = float(np.hypot(*d))
        mid = (p0 + p1) / 2
        self.box((mid[0], mid[1], bottom + height / 2), (length + thickness, thickness, height), math.atan2(d[1], d[0]), material)

    def column(self, center_xy, radius, height, segments=20, material=OBSTACLE):
        a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
        ring = np.stack([center_xy[0] + radius * np.cos(a), center_xy[1] + radius * np.sin(a)], axis=1)
        bottom = np.column_stack([ring, np.zeros(segments)])
        top = np.column_stack([ring, np.full(segments, height)])
        v = np.vstack([bottom, top, [[center_xy[0], center_xy[1], 0.0], [center_xy[0], center_xy[1], height]]])
        i = np.arange(segments)
        j = (i + 1) % segments
        cb, ct = 2 * segments, 2 * segments + 1
        sides = np.vstack([np.stack([i, j, j + segments], 1), np.stack([i, j + segments, i + segments], 1)])
        caps = np.vstack([np.stack([np.full(segments, cb), j, i], 1), np.stack([np.full(segments, ct), i + segments, j + segments], 1)])
        self._add(v, np.vstack([sides, caps]), material)

    def slabs(self, lo_xy, hi_xy, height, margin=0.5):
        """Floor (top at z = 0) and ceiling (bottom at z = height) covering a rectangle."""
        lo = np.asarray(lo_xy, float) - margin
        hi = np.asarray(hi_xy, float) + margin
        c = (lo + hi) / 2
        size = hi - lo
        t = WALL_THICKNESS_M
        self.box((c[0], c[1], -t / 2), (size[0], size[1], t), 0.0, FLOOR)
        self.box((c[0], c[1], height + t / 2), (size[0], size[1], t), 0.0, CEILING)

    def build(self, name, start_xy, start_yaw, goal_xy, mirror=False, closed=True) -> World:
        v = np.vstack(self.vertices)
        f = np.vstack(self.triangles)
        if mirror:
            v = v * np.array([1.0, -1.0, 1.0])
            f = f[:, ::-1]  # a reflection flips the winding; restore outward normals
            start_xy = (start_xy[0], -start_xy[1])
            start_yaw = -start_yaw
            goal_xy = None if goal_xy is None else (goal_xy[0], -goal_xy[1])
        return World(
            name=name,
            vertices_m=v.astype(np.float32),
            triangles=f.astype(np.int32),
            material=np.concatenate(self.material),
            surface_id=np.concatenate(self.surface),
            start_xy_m=(float(start_xy[0]), float(start_xy[1])),
            start_yaw_rad=float(start_yaw),
            default_goal_xy_m=None if goal_xy is None else (float(goal_xy[0]), float(goal_xy[1])),
            closed_solids=closed,
        )


def _corridor_x(b: _Builder, x0, x1, width, height, left=True, right=True):
    if left:
        b.wall((x0, width / 2), (x1, width / 2), height)
    if right:
        b.wall((x0, -width / 2), (x1, -width / 2), height)


def _straight(b, p: WorldParams, L):
    W, H = p.width_m, p.height_m
    _corridor_x(b, -BACK_SPACE_M, L, W, H)
    b.wall((-BACK_SPACE_M, -W / 2), (-BACK_SPACE_M, W / 2), H)
    b.wall((L, -W / 2), (L, W / 2), H)
    b.slabs((-BACK_SPACE_M, -W / 2), (L, W / 2), H)
    return (max(L - 1.5, L / 2), 0.0), ((-BACK_SPACE_M, -W / 2), (L, W / 2))


def _t_intersection(b, p: WorldParams, L):
    W, H, B = p.width_m, p.height_m, p.branch_length_m + p.width_m / 2
    _corridor_x(b, -BACK_SPACE_M, L, W, H)
    b.wall((-BACK_SPACE_M, -W / 2), (-BACK_SPACE_M, W / 2), H)
    b.wall((L + W, -B), (L + W, B), H)  # far wall of the crossing corridor
    b.wall((L, W / 2), (L, B), H)
    b.wall((L, -B), (L, -W / 2), H)
    b.wall((L, B), (L + W, B), H)
    b.wall((L, -B), (L + W, -B), H)
    b.slabs((-BACK_SPACE_M, -B), (L + W, B), H)
    return (L + W / 2, min(5.0, B - 1.5)), ((-BACK_SPACE_M, -B), (L + W, B))


def _left_turn(b, p: WorldParams, L):
    W, H, B = p.width_m, p.height_m, p.branch_length_m + p.width_m / 2
    b.wall((-BACK_SPACE_M, -W / 2), (L + W, -W / 2), H)
    b.wall((-BACK_SPACE_M, W / 2), (L, W / 2), H)
    b.wall((-BACK_SPACE_M, -W / 2), (-BACK_SPACE_M, W / 2), H)
    b.wall((L + W, -W / 2), (L + W, B), H)
    b.wall((L, W / 2), (L, B), H)
    b.wall((L, B), (L + W, B), H)
    b.slabs((-BACK_SPACE_M, -W / 2), (L + W, B), H)
    return (L + W / 2, min(5.0, B - 1.5)), ((-BACK_SPACE_M, -W / 2), (L + W, B))


def _curved(b, p: WorldParams, L):
    W, H, R = p.width_m, p.height_m, p.curve_radius_m
    if R <= W / 2 + WALL_THICKNESS_M:
        raise ValueError(f"world.curve_radius_m {R} m must exceed half the hallway width ({W / 2} m)")
    theta = math.radians(p.curve_angle_deg)
    _corridor_x(b, -BACK_SPACE_M, L, W, H)
    b.wall((-BACK_SPACE_M, -W / 2), (-BACK_SPACE_M, W / 2), H)

    def centre_line(phi, offset=0.0):  # offset > 0: towards the outside of the (left) turn
        r = R + offset
        return np.array([L + r * math.sin(phi), R - r * math.cos(phi)])

    for offset in (-W / 2, W / 2):
        r = R + offset
        n = max(4, int(math.ceil(r * theta / 0.3)))
        phis = np.linspace(0, theta, n + 1)
        for a0, a1 in zip(phis[:-1], phis[1:]):
            b.wall(centre_line(a0, offset), centre_line(a1, offset), H)
    b.wall(centre_line(theta, -W / 2), centre_line(theta, W / 2), H)
    pts = np.array([centre_line(a, o) for a in np.linspace(0, theta, 64) for o in (-W / 2, W / 2)])
    lo = np.minimum(pts.min(axis=0), (-BACK_SPACE_M, -W / 2))
    hi = pts.max(axis=0)
    b.slabs(lo, hi, H)
    goal = centre_line(theta - min(1.5 / R, theta / 2))
    return (float(goal[0]), float(goal[1])), (lo, hi)


def _open_hall(b, p: WorldParams, L, rng):
    H = p.height_m
    length, width = p.hall_size_m
    x0, x1, y0, y1 = -BACK_SPACE_M, length - BACK_SPACE_M, -width / 2, width / 2
    b.wall((x0, y0), (x1, y0), H)
    b.wall((x0, y1), (x1, y1), H)
    b.wall((x0, y0), (x0, y1), H)
    b.wall((x1, y0), (x1, y1), H)
    b.slabs((x0, y0), (x1, y1), H)
    goal = (min(10.0, x1 - 1.5), float(np.clip(5.0, y0 + 1.5, y1 - 1.5)))
    placed: list[np.ndarray] = []
    keep_clear = [np.zeros(2), np.asarray(goal)]
    r = p.column_radius_m
    for _ in range(p.columns * 50):
        if len(placed) >= p.columns:
            break
        c = np.array([rng.uniform(x0 + 1.0, x1 - 1.0), rng.uniform(y0 + 1.0, y1 - 1.0)])
        if any(np.linalg.norm(c - k) < 2.0 + r for k in keep_clear):
            continue
        if any(np.linalg.norm(c - q) < 1.0 + 2 * r for q in placed):
            continue
        placed.append(c)
        b.column(c, r, H)
    return goal, ((x0, y0), (x1, y1))


def _dead_end(b, p: WorldParams, L):
    W, H = p.width_m, p.height_m
    room = 4.0  # a sealed room behind the end wall holds the (unreachable) goal
    _corridor_x(b, -BACK_SPACE_M, L + room, W, H)
    b.wall((-BACK_SPACE_M, -W / 2), (-BACK_SPACE_M, W / 2), H)
    b.wall((L, -W / 2), (L, W / 2), H)
    b.wall((L + room, -W / 2), (L + room, W / 2), H)
    b.slabs((-BACK_SPACE_M, -W / 2), (L + room, W / 2), H)
    return (L + room / 2, 0.0), ((-BACK_SPACE_M, -W / 2), (L, W / 2))


def _random_obstacles(b, p: WorldParams, L, rng, area, varied: bool = False, keep_clear_x=(), keep_clear_xy=()):
    """Boxes and columns along the main corridor, always leaving ``obstacle_passage_m`` free on one side.

    ``varied`` (randomised worlds): boxes get independent length, width and height (else cubes of
    0.3-0.6 m footprint); ``keep_clear_x``: positions (door frames) no obstacle may stand beside;
    ``keep_clear_xy``: points (the goal) kept 0.5 m clear of every obstacle.
    """
    W = p.width_m
    lo, hi = area
    x_end = min(hi[0], L) - 1.0 if L > 0 else hi[0] - 1.0
    if x_end <= 2.0:
        return
    half = W / 2 if L > 0 else (hi[1] - lo[1]) / 2
    passage = p.obstacle_passage_m
    last_x = -np.inf
    for x in np.sort(rng.uniform(2.0, x_end, p.random_obstacles)):
        if varied:
            footprint = rng.uniform(0.3, 0.9, 2)
            size = float(footprint.max())
            reach = float(np.hypot(*footprint)) / 2
        else:
            size = rng.uniform(0.3, 0.6)
            reach = size / math.sqrt(2.0)  # half-diagonal: a box turned by any yaw stays within it
        # Offset |y| toward one wall so the far side keeps the passage: half + |y| - reach >= passage.
        lo_y, hi_y = max(0.0, passage - half + reach), half - reach
        side = rng.choice([-1.0, 1.0])
        # Two obstacles side by side could close the corridor: keep them apart along x.
        if lo_y > hi_y or x - last_x < 2 * reach + 0.6 or any(abs(x - d) < reach + 0.6 for d in keep_clear_x):
            continue
        last_x = x
        y = side * rng.uniform(lo_y, hi_y)
        if any(math.hypot(x - kx, y - ky) < reach + 0.5 for kx, ky in keep_clear_xy):
            continue
        if rng.random() < 0.5:
            b.column((x, y), (float(footprint.min()) if varied else size) / 2, p.height_m)
        elif varied:
            h = rng.uniform(0.4, 1.8)
            b.box((x, y, h / 2), (footprint[0], footprint[1], h), rng.uniform(0, np.pi), OBSTACLE)
        else:
            h = rng.uniform(0.5, 1.4)
            b.box((x, y, h / 2), (size, size, h), rng.uniform(0, np.pi), OBSTACLE)


def _explicit_obstacles(b, p: WorldParams, mirror: bool):
    """Obstacles are given in the final frame; pre-mirror them when the world gets mirrored."""
    f = -1.0 if mirror else 1.0
    for ob in p.obstacles:
        cxy = (ob.center_xy_m[0], f * ob.center_xy_m[1])
        if isinstance(ob, BoxObstacle):
            sx, sy, sz = ob.size_m
            b.box((cxy[0], cxy[1], ob.bottom_m + sz / 2), (sx, sy, sz), f * math.radians(ob.yaw_deg), OBSTACLE)
        elif isinstance(ob, ColumnObstacle):
            b.column(cxy, ob.radius_m, p.height_m)
        elif isinstance(ob, DoorFrameObstacle):
            yaw = f * math.radians(ob.yaw_deg)
            span = ob.span_m if ob.span_m is not None else p.width_m
            across = np.array([-math.sin(yaw), math.cos(yaw)])  # left of the travel direction
            c = np.asarray(cxy, float)
            post = (span - ob.opening_width_m) / 2
            if post <= 0:
                raise ValueError(f"door-frame opening {ob.opening_width_m} m is wider than its span {span} m")
            for side in (-1, 1):
                pc = c + across * side * (ob.opening_width_m / 2 + post / 2)
                b.box((pc[0], pc[1], p.height_m / 2), (ob.depth_m, post, p.height_m), yaw, WALL)
            lintel = p.height_m - ob.opening_height_m
            if lintel > 0:
                b.box((c[0], c[1], ob.opening_height_m + lintel / 2), (ob.depth_m, ob.opening_width_m, lintel), yaw, WALL)


# Ranges of randomised shapes (docs/simulator.md, "Randomised worlds").
RANDOM_WIDTH_M = (1.6, 4.0)
RANDOM_HEIGHT_M = (2.2, 3.5)
RANDOM_OBSTACLES = (0, 6)  # boxes and columns along the main corridor
RANDOM_DOOR_FRAMES = (0, 2)
RANDOM_HALL_COLUMNS = (4, 16)


def randomized_shape(p: WorldParams, seed: int) -> WorldParams:
    """``p`` with its shape drawn from ``seed`` (``appearance.randomize`` with ``shapes``).

    Draws the hallway width and height, the arm length, the curve, the open hall's size and
    columns, the number of random obstacles (boxes of independent sides and columns) and door
    frames across the main corridor. Door openings are at least ``obstacle_passage_m`` wide, so
    a randomised world stays as navigable as its family; explicit obstacles are kept.
    """
    rng = np.random.default_rng([int(seed), zlib.crc32(p.family.encode("utf-8")), 0x5A9E])  # families of a seed differ
    u = rng.uniform
    width = u(*RANDOM_WIDTH_M)
    height = u(*RANDOM_HEIGHT_M)
    update = {
        "width_m": width,
        "height_m": height,
        "branch_length_m": u(5.0, 8.0),
        "curve_radius_m": u(max(4.0, width / 2 + 0.5), 9.0),
        "curve_angle_deg": u(60.0, 120.0),
        "hall_size_m": [u(12.0, 18.0), u(10.0, 16.0)],
        "columns": int(rng.integers(RANDOM_HALL_COLUMNS[0], RANDOM_HALL_COLUMNS[1] + 1)),
        "column_radius_m": u(0.12, 0.35),
        "random_obstacles": int(rng.integers(RANDOM_OBSTACLES[0], RANDOM_OBSTACLES[1] + 1)),
    }
    doors = []
    L = p.length_m if p.length_m is not None else DEFAULT_LENGTH_M[p.family]
    widest = width - 0.3  # posts of at least 0.15 m
    narrowest = max(0.9, p.obstacle_passage_m)
    n_doors = int(rng.integers(RANDOM_DOOR_FRAMES[0], RANDOM_DOOR_FRAMES[1] + 1))
    if p.family != "open-hall-columns" and L - 1.0 > 1.5 and widest >= narrowest:
        for x in np.sort(u(1.5, L - 1.0, n_doors)):
            if doors and x - doors[-1].center_xy_m[0] < 1.5:
                continue
            doors.append(DoorFrameObstacle(
                kind="door-frame", center_xy_m=[float(x), 0.0], opening_width_m=u(narrowest, widest),
                opening_height_m=u(1.9, min(2.3, height - 0.15)), depth_m=u(0.1, 0.3),
            ))
    update["obstacles"] = list(p.obstacles) + doors
    return p.model_copy(update=update)


def build_world(p: WorldParams, seed: int) -> World:
    """The world a config describes: a mesh file or a seeded procedural family."""
    if p.mesh_path is not None:
        return load_mesh_world(p.mesh_path, p.mesh_up_axis, p)
    shaped = p.appearance.randomize and p.appearance.shapes
    n_explicit = len(p.obstacles)
    if shaped:
        p = randomized_shape(p, p.appearance.seed if p.appearance.seed is not None else seed)
    rng = np.random.default_rng([seed, 0x57A1D])
    b = _Builder()
    L = p.length_m if p.length_m is not None else DEFAULT_LENGTH_M[p.family]
    family = p.family
    mirror = p.mirror
    if family == "straight-hallway":
        goal, area = _straight(b, p, L)
    elif family == "t-intersection":
        goal, area = _t_intersection(b, p, L)
    elif family in ("left-turn", "right-turn"):
        goal, area = _left_turn(b, p, L)
        mirror = mirror != (family == "right-turn")
    elif family == "curved-hallway":
        goal, area = _curved(b, p, L)
    elif family == "open-hall-columns":
        goal, area = _open_hall(b, p, L, rng)
        L = 0.0
    elif family == "dead-end":
        goal, area = _dead_end(b, p, L)
    else:  # pragma: no cover - the Literal type rules this out
        raise ValueError(f"unknown world family {family!r}")
    if p.random_obstacles:
        doors_x = [ob.center_xy_m[0] for ob in p.obstacles[n_explicit:]]
        _random_obstacles(b, p, L, rng, area, varied=shaped, keep_clear_x=doors_x, keep_clear_xy=[goal] if shaped else [])
    _explicit_obstacles(b, p, mirror)
    start = tuple(p.start_xy_m) if p.start_xy_m is not None else (0.0, 0.0)
    # an explicit start is given in the final (mirrored) frame: un-mirror it before build()
    if p.start_xy_m is not None and mirror:
        start = (start[0], -start[1])
    return b.build(family, start, math.radians(p.start_yaw_deg) * (-1 if mirror else 1), goal, mirror=mirror)


def load_mesh_world(path, up_axis: str = "z", p: Optional[WorldParams] = None) -> World:
    """A triangle mesh file (PLY, OBJ, STL) as the world; materials from the face normals."""
    from mononav_core.open3d_loader import import_open3d

    o3d = import_open3d()
    try:
        mesh = o3d.io.read_triangle_mesh(str(path))
    except Exception as exc:  # Open3D raises RuntimeError on some malformed files
        raise InputError(f"{path}: cannot read the world mesh ({exc})") from None
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.triangles, dtype=np.int64)
    if len(f) == 0 or len(v) == 0:
        raise InputError(f"{path}: not a readable triangle mesh (PLY, OBJ or STL with faces); no triangles were loaded")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{path}: the mesh has non-finite vertex coordinates")
    if up_axis == "y":
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # y-up -> z-up (rotate +90 deg about x)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    nz = n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-12)
    mid_z = v[f].mean(axis=1)[:, 2]
    z_mid = (v[:, 2].min() + v[:, 2].max()) / 2
    # Horizontal faces low in the scene are floor, high ones ceiling (winding may be arbitrary).
    horizontal = np.abs(nz) > 0.8
    material = np.where(horizontal & (mid_z < z_mid), FLOOR, np.where(horizontal, CEILING, WALL)).astype(np.uint8)
    start = tuple(p.start_xy_m) if p is not None and p.start_xy_m is not None else (0.0, 0.0)
    yaw = math.radians(p.start_yaw_deg) if p is not None else 0.0
    return World(
        name=f"mesh:{path}",
        vertices_m=v.astype(np.float32),
        triangles=f.astype(np.int32),
        material=material,
        surface_id=np.zeros(len(f), np.int32),
        start_xy_m=(float(start[0]), float(start[1])),
        start_yaw_rad=yaw,
        default_goal_xy_m=None,
        closed_solids=False,
    )
