"""FlightLogger: MonoNav data -> Rerun entities (see :mod:`.entities`).

Used live by the hooks and after the fact by ``mononav view``, so both give the same
recording. Every method sets both timelines (vehicle clock, frame index) before logging.
Images are scaled by ``image_scale`` and colour images JPEG-compressed: a 60 s flight logs a
few hundred frames, and raw 640x480 RGB would make the file hundreds of MB.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

import numpy as np

from . import entities as E
from .settings import RerunParams

# Height colour ramp (blue, cyan, green, yellow, red) for map points: floor to ceiling.
_RAMP = np.array([[48, 18, 160], [30, 150, 220], [60, 200, 90], [240, 210, 40], [220, 50, 30]], dtype=np.float64)
FEASIBLE_RGB = np.array([40, 200, 80])
INFEASIBLE_RGB = np.array([220, 50, 40])
CHOSEN_RGB = (255, 230, 0)
PATH_ESTIMATED_RGB = (80, 160, 255)
PATH_TRUE_RGB = (255, 255, 255)
PATH_PERIOD_S = 0.25


def height_colors(z_m: np.ndarray, lo_m: float = 0.0, hi_m: float = 2.5) -> np.ndarray:
    """(N,) heights -> (N, 3) uint8 along the ramp, clipped to [lo_m, hi_m]."""
    t = np.clip((np.asarray(z_m, dtype=np.float64) - lo_m) / max(hi_m - lo_m, 1e-9), 0.0, 1.0)
    x = t * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[:, None]
    return ((1 - f) * _RAMP[i] + f * _RAMP[i + 1]).astype(np.uint8)


def candidate_colors(feasible: np.ndarray, clearance_m: Optional[np.ndarray], required_m: float) -> np.ndarray:
    """Feasible: green, darker the closer to the margin; infeasible: red. (K, 3) uint8."""
    feasible = np.asarray(feasible, dtype=bool)
    if clearance_m is None:
        shade = np.ones(len(feasible))
    else:
        c = np.asarray(clearance_m, dtype=np.float64)
        span = max(required_m, 1e-3)
        shade = np.clip(0.35 + 0.65 * (c - required_m) / span, 0.35, 1.0)
    rgb = np.where(feasible[:, None], FEASIBLE_RGB[None, :] * shade[:, None], INFEASIBLE_RGB[None, :])
    return rgb.astype(np.uint8)


def mesh_edges(vertices_m, triangles, crease_deg: float = 10.0) -> np.ndarray:
    """(E, 2, 3) float32 segments: the mesh's outline and creases (edges whose two faces meet at
    more than ``crease_deg``, or with one face), each once; the diagonals that split a flat wall
    into triangles are left out."""
    v = np.asarray(vertices_m, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    face = np.tile(np.arange(len(t)), 3)
    keys, inverse, counts = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    keep = counts != 2
    two = np.flatnonzero(counts == 2)
    if len(two):
        order = np.argsort(inverse, kind="stable")
        starts = np.searchsorted(inverse[order], two)
        f1, f2 = face[order[starts]], face[order[starts + 1]]
        keep[two] = np.abs(np.sum(n[f1] * n[f2], axis=1)) < np.cos(np.radians(crease_deg))
    return v[keys[keep]].astype(np.float32)


def thin(points: np.ndarray, cap: int) -> np.ndarray:
    """At most ``cap`` points, evenly strided (deterministic: the same map gives the same picture)."""
    if cap <= 0:
        return points[:0]
    if len(points) <= cap:
        return points
    return points[:: int(np.ceil(len(points) / cap))]


class FlightLogger:
    """Writes one flight into ``rec`` (a ``rerun.RecordingStream``)."""

    def __init__(self, rec, params: Optional[RerunParams] = None):
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.params = params or RerunParams()
        self.frame_index = 0
        self.time_s = 0.0
        self._est: list = []
        self._true: list = []
        self._last_map_s: Optional[float] = None
        self._last_path_s: Optional[float] = None
        self._camera_logged: set = set()

    # -- time -------------------------------------------------------------------------------
    def at(self, time_s: Optional[float] = None, frame: Optional[int] = None) -> None:
        if time_s is not None and np.isfinite(time_s):
            self.time_s = float(time_s)
        if frame is not None:
            self.frame_index = int(frame)
        self.rec.set_time(E.TIME, duration=self.time_s)
        self.rec.set_time(E.FRAME, sequence=self.frame_index)

    # -- static scene -----------------------------------------------------------------------
    def world(self, goal_world_m=None, mesh_vertices_m=None, mesh_triangles=None) -> None:
        rr = self.rr
        self.rec.log(E.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if mesh_vertices_m is not None and mesh_triangles is not None and len(mesh_triangles):
            # As a wireframe: the hallway's walls and ceiling as a solid would hide everything inside.
            self.rec.log(E.WORLD_MESH, rr.LineStrips3D(mesh_edges(mesh_vertices_m, mesh_triangles), colors=[(160, 160, 170)],
                                                       radii=0.008), static=True)
        if goal_world_m is not None:
            self.rec.log(E.GOAL, rr.Points3D([np.asarray(goal_world_m, dtype=np.float32)], radii=0.15,
                                             colors=[(255, 0, 255)], labels=["goal"]), static=True)
        self.rec.log(f"{E.VEHICLE}/body", rr.Arrows3D(vectors=[[0.3, 0, 0], [0, 0.2, 0], [0, 0, 0.2]],
                                                      colors=[(255, 60, 60), (60, 255, 60), (60, 60, 255)]), static=True)

    def provenance(self, block: Mapping[str, Any]) -> None:
        """The ``mononav`` recording property: version, commit, date, command line and config
        hash (a value that is None, as the commit outside a git checkout, is left out)."""
        values = {key: str(value) for key, value in block.items() if value is not None}
        self.rec.send_property(E.PROVENANCE, self.rr.AnyValues(**values))

    # -- images -----------------------------------------------------------------------------
    def _scaled(self, image: np.ndarray, nearest: bool = False) -> np.ndarray:
        s = self.params.image_scale
        if s >= 1.0:
            return image
        import cv2

        h, w = image.shape[:2]
        size = (max(1, int(round(w * s))), max(1, int(round(h * s))))
        return cv2.resize(image, size, interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR)

    def _color(self, path: str, image_rgb: np.ndarray) -> None:
        import cv2

        img = self._scaled(np.ascontiguousarray(image_rgb, dtype=np.uint8))
        # OpenCV's encoder: a few times faster than the SDK's own compress() here.
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.params.jpeg_quality])
        if ok:
            self.rec.log(path, self.rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))

    def fisheye(self, image_rgb: np.ndarray) -> None:
        self._color(E.FISHEYE, image_rgb)

    def view(self, i: int, image_rgb: Optional[np.ndarray], depth_m: Optional[np.ndarray], camera=None,
             T_world_camera: Optional[np.ndarray] = None) -> Optional[float]:
        """One retargeted view, its depth (0 = no estimate) and its valid-pixel share."""
        if image_rgb is not None:
            self._color(E.view_image(i), image_rgb)
        share = None
        if depth_m is not None:
            d = np.asarray(depth_m, dtype=np.float32)
            valid = np.isfinite(d) & (d > 0)
            share = float(valid.mean()) if d.size else 0.0
            # uint16 millimetres (0 = no estimate), as the MonoNav dataset stores depth: half the
            # bytes of float32 and what the viewer's depth colouring expects.
            mm = np.clip(np.where(valid, d * 1000.0, 0.0), 0, 65535).astype(np.uint16)
            self.rec.log(E.view_depth(i), self.rr.DepthImage(self._scaled(mm, nearest=True), meter=1000.0, colormap="turbo"))
            self.rec.log(f"{E.PLOT_VALID}/view{i}", self.rr.Scalars(share))
        if i == 0 and T_world_camera is not None:
            self.camera_pose(T_world_camera, camera)
        return share

    def camera_pose(self, T_world_camera: np.ndarray, camera=None) -> None:
        """The first view's pose and frustum in the 3D panel."""
        rr = self.rr
        T = np.asarray(T_world_camera, dtype=np.float64)
        self.rec.log(E.CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        K = getattr(camera, "K", None)
        if K is not None and "pinhole" not in self._camera_logged:
            h, w = camera.shape
            self.rec.log(E.CAMERA, rr.Pinhole(image_from_camera=np.asarray(K), resolution=[w, h],
                                              camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.3), static=True)
            self._camera_logged.add("pinhole")

    def timings(self, timings_ms: dict) -> None:
        for key, value in timings_ms.items():
            self.rec.log(f"{E.PLOT_TIMING}/{key}", self.rr.Scalars(float(value)))

    # -- poses and paths --------------------------------------------------------------------
    def vehicle(self, T_world_body: np.ndarray, true_position_m=None) -> None:
        rr = self.rr
        T = np.asarray(T_world_body, dtype=np.float64)
        self.rec.log(E.VEHICLE, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self._est.append(T[:3, 3].astype(np.float32))
        if true_position_m is not None:
            self._true.append(np.asarray(true_position_m, dtype=np.float32))
        if self._last_path_s is None or self.time_s - self._last_path_s >= PATH_PERIOD_S:
            self.paths()

    def paths(self) -> None:
        """The flown paths so far (logged every PATH_PERIOD_S of vehicle time and at the end:
        each row holds the whole path, so logging every step would grow as steps squared)."""
        rr = self.rr
        self._last_path_s = self.time_s
        if len(self._est) > 1:
            self.rec.log(E.PATH_ESTIMATED, rr.LineStrips3D([np.array(self._est)], colors=[PATH_ESTIMATED_RGB], radii=0.02))
        if len(self._true) > 1:
            self.rec.log(E.PATH_TRUE, rr.LineStrips3D([np.array(self._true)], colors=[PATH_TRUE_RGB], radii=0.02))

    def progress(self, value: Optional[float]) -> None:
        if value is not None and np.isfinite(value):
            self.rec.log(E.PLOT_PROGRESS, self.rr.Scalars(float(value)))

    # -- planning ---------------------------------------------------------------------------
    def candidates(self, candidates: Optional[np.ndarray], feasible: Optional[np.ndarray],
                   chosen_path: Optional[np.ndarray], clearance_m: Optional[np.ndarray], required_m: float,
                   chosen_clearance_m: Optional[float] = None) -> None:
        """Every candidate coloured by feasibility and clearance; the chosen path highlighted
        (cleared on a stop). Always one row on CANDIDATES per call (empty when none)."""
        rr = self.rr
        if candidates is not None and len(candidates):
            c = np.asarray(candidates, dtype=np.float32)
            f = np.ones(len(c), bool) if feasible is None else np.asarray(feasible, dtype=bool)
            labels = None
            if clearance_m is not None:
                labels = [f"{'ok' if ok else 'blocked'} {cl:.2f} m" for ok, cl in zip(f, clearance_m)]
            self.rec.log(E.CANDIDATES, rr.LineStrips3D(list(c), colors=candidate_colors(f, clearance_m, required_m),
                                                       radii=0.012, labels=labels, show_labels=False))
            self.rec.log(E.PLOT_FEASIBLE, rr.Scalars(float(f.sum())))
        elif chosen_path is not None:
            self.rec.log(E.CANDIDATES, rr.LineStrips3D([np.asarray(chosen_path, dtype=np.float32)],
                                                       colors=[FEASIBLE_RGB.astype(np.uint8)], radii=0.012))
        else:
            self.rec.log(E.CANDIDATES, rr.LineStrips3D([]))
        if chosen_path is not None and len(chosen_path) > 1:
            self.rec.log(E.CHOSEN, rr.LineStrips3D([np.asarray(chosen_path, dtype=np.float32)], colors=[CHOSEN_RGB], radii=0.03))
        else:
            self.rec.log(E.CHOSEN, rr.Clear(recursive=False))
        if chosen_clearance_m is not None and np.isfinite(chosen_clearance_m):
            self.rec.log(f"{E.PLOT_CLEARANCE}/chosen", rr.Scalars(float(chosen_clearance_m)))
        self.rec.log(f"{E.PLOT_CLEARANCE}/required", rr.Scalars(float(required_m)))

    # -- map --------------------------------------------------------------------------------
    def map_points(self, occupied_world_m: np.ndarray, voxel_m: float = 0.05) -> None:
        p = thin(np.asarray(occupied_world_m, dtype=np.float32).reshape(-1, 3), self.params.max_map_points)
        self.rec.log(E.MAP_OCCUPIED, self.rr.Points3D(p, colors=height_colors(p[:, 2]), radii=float(voxel_m) * 0.5))

    def map_due(self) -> bool:
        if self.params.max_map_points <= 0:
            return False
        return self._last_map_s is None or self.time_s - self._last_map_s >= self.params.map_period_s

    def map_snapshot(self, map_backend, height_m: float) -> None:
        """Occupied cells and, at flight height, the cells the map has observed."""
        self._last_map_s = self.time_s
        occupied = np.asarray(map_backend.occupied_points(), dtype=np.float64).reshape(-1, 3)
        self.map_points(occupied, float(getattr(map_backend, "voxel_size_m", 0.05)))
        if self.params.known_slice:
            self.known_slice(map_backend, occupied, height_m)

    def known_slice(self, map_backend, occupied: np.ndarray, height_m: float) -> None:
        ref = [occupied[:, :2]] if len(occupied) else []
        ref += [np.array(self._est)[:, :2]] if self._est else []
        if not ref:
            return
        xy = np.concatenate(ref)
        lo, hi = xy.min(axis=0) - 1.0, xy.max(axis=0) + 1.0
        cell = float(map_backend.known_cell_m or getattr(map_backend, "voxel_size_m", 0.1))
        cell = max(cell, 0.1)
        area = float(np.prod(hi - lo))
        cell = max(cell, float(np.sqrt(area / self.params.max_known_cells)))
        xs = np.arange(lo[0], hi[0], cell) + cell / 2
        ys = np.arange(lo[1], hi[1], cell) + cell / 2
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, height_m)], axis=1)
        known = np.asarray(map_backend.known(pts), dtype=bool)
        self.rec.log(E.MAP_KNOWN, self.rr.Points3D(pts[known].astype(np.float32), colors=[(190, 190, 200)],
                                                   radii=cell * 0.15))

    # -- events -----------------------------------------------------------------------------
    def event(self, text: str, level: str = "INFO") -> None:
        self.rec.log(E.EVENTS, self.rr.TextLog(text, level=level))

    def collision(self, point_world_m) -> None:
        self.rec.log(E.COLLISION, self.rr.Points3D([np.asarray(point_world_m, dtype=np.float32)], radii=0.2,
                                                   colors=[(255, 0, 0)], labels=["collision"]))

    def outcome(self, summary: dict) -> None:
        self.paths()
        outcome = summary.get("outcome", "?")
        level = "INFO" if outcome == "goal_reached" else ("ERROR" if outcome in ("error", "collision") else "WARN")
        code = f" [{summary['stop_code']}]" if summary.get("stop_code") else ""
        self.event(f"run ended: {outcome}{code}: {summary.get('reason', '')} "
                   f"(progress {summary.get('progress_to_goal')}, replans {summary.get('replans')}, "
                   f"recoveries {summary.get('recoveries') or {}})", level)
        if summary.get("collision_point_world_m"):
            self.collision(summary["collision_point_world_m"])


def plan_clearances(result, map_backend) -> Optional[np.ndarray]:
    """Per-candidate minimum clearance: the planner's own (``info['min_clearance_m']``, what it
    decided on) or, failing that, the map's lower bound along each candidate."""
    cand = getattr(result, "candidates", None)
    if cand is None:
        return None
    own = (getattr(result, "info", None) or {}).get("min_clearance_m")
    if isinstance(own, Sequence) and len(own) == len(cand):
        return np.asarray(own, dtype=np.float64)
    c = np.asarray(cand, dtype=np.float64)
    K, M = c.shape[:2]
    return np.asarray(map_backend.clearance(c.reshape(-1, 3)), dtype=np.float64).reshape(K, M).min(axis=1)
