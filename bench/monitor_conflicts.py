"""Which depth readings make the collision monitor intervene, and would the truth have?

Flies one episode (the same overrides as a suite's episode) with the ground-truth depth of every
view kept, and for every setpoint the monitor slows or stops on its depth source:

- re-checks it against the true depth of the same frames (exact envelope, k = 1, no map): would
  the truth have slowed it too?
- names the reading that caused it: the block whose admissible segment comes nearest the first
  conflicting path sample, with its reading d, the envelope's nearest surface z_lo = d / k, the
  truth g of the same block, where it lies (ahead / beside, height) and how many of the frame's
  blocks lie within the zone at that sample (one speck, or a surface).

One row per intervention in ``conflicts.csv`` in the output folder, and a short table on stdout.

    python bench/monitor_conflicts.py --family t-intersection --seed 4 --out /tmp/conf_t4
    python bench/monitor_conflicts.py --family straight-hallway --seed 4 --out /tmp/conf_s4 \
        --set run.collision_monitor.depth_near_factor=1.6
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from mononav_core import collision_monitor as cm
from mononav_core import monitor_depth
from mononav_core.config import load_config
from mononav_core.monitor_settings import CollisionMonitorSettings
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

REPO = Path(__file__).resolve().parents[1]


def per_segment_distances(point: np.ndarray, near: np.ndarray, far: np.ndarray, inflation: np.ndarray,
                          half_height_m: float) -> np.ndarray:
    """(N,) the horizontal distance from one point to each segment's part in its height band
    (segment_distances without the min over segments; inf where a segment misses the band)."""
    lo = point[2] - half_height_m - inflation
    hi = point[2] + half_height_m + inflation
    dz = far[:, 2] - near[:, 2]
    flat = np.abs(dz) < 1e-12
    safe = np.where(flat, 1.0, dz)
    ta, tb = (lo - near[:, 2]) / safe, (hi - near[:, 2]) / safe
    t_min, t_max = np.minimum(ta, tb), np.maximum(ta, tb)
    keep = np.where(flat, (near[:, 2] >= lo) & (near[:, 2] <= hi), (t_max >= 0.0) & (t_min <= 1.0))
    t0 = np.where(flat, 0.0, np.clip(t_min, 0.0, 1.0))[:, None]
    t1 = np.where(flat, 1.0, np.clip(t_max, 0.0, 1.0))[:, None]
    a = near[:, :2] + t0 * (far[:, :2] - near[:, :2])
    b = near[:, :2] + t1 * (far[:, :2] - near[:, :2])
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(L2 > 0, np.einsum("ij,ij->i", point[None, :2] - a, ab) / L2, 0.0)
    u = np.clip(np.nan_to_num(u), 0.0, 1.0)
    diff = point[None, :2] - (a + u[:, None] * ab)
    d = np.sqrt(np.einsum("ij,ij->i", diff, diff)) - inflation
    return np.where(keep, d, np.inf)


class Probe:
    """Patches a CollisionMonitor class's methods for one episode (restored by ``close``)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        self.truth_settings = None
        self._orig = {n: getattr(cm.CollisionMonitor, n) for n in ("add_frame", "_zones", "_depth_distances")}
        probe = self

        def add_frame(mon, record, now_s):
            probe._orig["add_frame"](mon, record, now_s)
            if not mon.active:
                return
            # The same frame with the truth as its depth, in a shadow monitor (k = 1, no near law).
            if not hasattr(mon, "_truth"):
                s = mon.settings.model_copy(update={"depth_near_factor": 1.0, "depth_near_knee_m": 0.0,
                                                    "use_map": False, "crawl_s": None})
                mon._truth = cm.CollisionMonitor(s, mon.T_body_camera, mon.max_duration_s)
                mon._block_info = deque()
            truth_depths = tuple(replace(d, depth_m=v.ground_truth_depth_m.astype(np.float32))
                                 for v, d in zip(record.views, record.depths))
            probe._orig["add_frame"](mon._truth, replace(record, depths=truth_depths), now_s)
            # Per block of each view, the reading's block minimum and the truth's (same selection as reduce_view).
            info = []
            for v, d in zip(record.views, record.depths):
                fo_block = mon.frames[-1][0].block_px
                dm = np.asarray(d.depth_m, dtype=np.float64)
                g = np.asarray(v.ground_truth_depth_m, dtype=np.float64)
                ok = np.isfinite(dm) & (dm > 0)
                dmin = monitor_depth._block_reduce(np.where(ok, dm, np.inf), fo_block, np.minimum, np.inf)
                gmin = monitor_depth._block_reduce(np.where(np.isfinite(g), g, np.inf), fo_block, np.minimum, np.inf)
                dmin[~np.isfinite(dmin)] = np.nan
                law = mon.law
                lo_all = np.minimum(dmin / law.k, cm.nearest_surface_m(dmin, mon.settings.depth_law_margin, law.knee_m,
                                                                     law.exponent, law.max_factor))
                vv, uu = np.nonzero(np.isfinite(dmin) & (lo_all <= mon.settings.max_range_m))
                info.append((vv, uu, dmin[vv, uu], gmin[vv, uu], dmin.shape))
            mon._block_info.append(info)
            while len(mon._block_info) > len(mon.frames):
                mon._block_info.popleft()

        def _depth_distances(mon, body_pts, state, now_s, reach_m):
            mon._last_call = (body_pts, state, now_s, reach_m)
            return probe._orig["_depth_distances"](mon, body_pts, state, now_s, reach_m)

        def _zones(mon, setpoint, state, now_s, map_clearance):
            decision, own_m = probe._orig["_zones"](mon, setpoint, state, now_s, map_clearance)
            if decision.zone is not None and hasattr(mon, "_truth"):
                probe.record(mon, setpoint, state, now_s, decision)
            return decision, own_m

        cm.CollisionMonitor.add_frame = add_frame
        cm.CollisionMonitor._zones = _zones
        cm.CollisionMonitor._depth_distances = _depth_distances

    def close(self) -> None:
        for n, f in self._orig.items():
            setattr(cm.CollisionMonitor, n, f)

    def record(self, mon, setpoint, state, now_s, decision) -> None:
        s = mon.settings
        truth = mon._truth
        truth.frames = deque(list(truth.frames)[-len(mon.frames):])
        truth.history = mon.history
        truth.measured_latency_s = mon.measured_latency_s
        t_dec, _ = self._orig["_zones"](truth, setpoint, state, now_s, None)
        row: dict[str, Any] = {"time_s": round(now_s, 3), "zone": decision.zone, "source": decision.source,
                               "scale": round(decision.scale, 3), "free_m": decision.free_m,
                               "speed": round(math.hypot(setpoint.vx_m_s, setpoint.vy_m_s), 3),
                               "yaw_rate": round(setpoint.yaw_rate_rad_s, 3),
                               "truth_zone": t_dec.zone or "", "truth_free_m": t_dec.free_m}
        if decision.source == "depth" and decision.free_m is not None:
            row.update(self.culprit(mon, decision.free_m, s))
        self.rows.append(row)

    def culprit(self, mon, free_m: float, s: CollisionMonitorSettings) -> dict[str, Any]:
        body_pts, state, now_s, _ = mon._last_call
        h = s.sample_spacing_m
        j = min(len(body_pts) - 1, int(round(free_m / h)) + 1)
        r_slow = s.body_radius_m + s.slowdown_margin_m + 0.5 * h
        best: dict[str, Any] = {}
        n_in = 0
        recent = [(views, info) for views, info in zip(mon.frames, mon._block_info)
                  if views and now_s - views[0].time_s <= s.max_frame_age_s]
        for views, info in recent:
            for rel in mon._placements(views[0], state, now_s):
                c, si = math.cos(rel[2]), math.sin(rel[2])
                p = body_pts[j]
                pt = np.array([rel[0] + c * p[0] - si * p[1], rel[1] + si * p[0] + c * p[1],
                               p[2] + (float(state.height_m) - views[0].height_m)])
                for fo, (vv, uu, dmin, gmin, shape) in zip(views, info):
                    d = per_segment_distances(pt, fo.near, fo.far, fo.inflation, s.body_half_height_m)
                    inside = d < r_slow
                    n_in += int(inside.sum())
                    i = int(np.argmin(d))
                    if not np.isfinite(d[i]) or (best and d[i] >= best["_d"]):
                        continue
                    ray_v = (vv[i] - fo.camera.cy) / fo.camera.fy
                    ray_u = (uu[i] - fo.camera.cx) / fo.camera.fx
                    g = float(gmin[i])
                    # Where the true surface of that pixel is, in the level frame of the capture.
                    p_true = fo.T_level_view[:3, :3] @ (np.array([ray_u, ray_v, 1.0]) * g) + fo.T_level_view[:3, 3]
                    rel_true = p_true[:2] - rel[:2]
                    ahead = c * rel_true[0] + si * rel_true[1]
                    side = -si * rel_true[0] + c * rel_true[1]
                    best = {"_d": float(d[i]), "dist_m": round(float(d[i]), 3), "reading_m": round(float(dmin[i]), 3),
                            "z_lo_m": round(float(dmin[i]) / mon.law.k, 3), "true_m": round(g, 3),
                            "true_over_reading": round(g / float(dmin[i]), 3),
                            "pixel_v": int(vv[i]), "pixel_u": int(uu[i]), "rows": shape[0], "cols": shape[1],
                            "true_ahead_m": round(float(ahead), 3), "true_side_m": round(float(side), 3),
                            "true_height_m": round(float(p_true[2]), 3),
                            "frame_age_s": round(now_s - fo.time_s, 3)}
        best.pop("_d", None)
        best["blocks_in_zone"] = n_in
        return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "default.yaml")
    ap.add_argument("--family", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    registry = PluginRegistry()
    config = load_config(args.config, registry, overrides=[
        f"vehicle.world.family={json.dumps(args.family)}", "vehicle.world.random_obstacles=2", "vehicle.world.obstacles=[]",
        'depth={"type": "compact"}', *args.overrides, f"seed={args.seed}"])
    probe = Probe()
    try:
        summary, _ = execute_run(config, registry, args.out, load_installed_hooks=False, ground_truth_views=True,
                                 overwrite=True)
    finally:
        probe.close()
    keys = sorted({k for r in probe.rows for k in r}, key=lambda k: list(probe.rows[0]).index(k) if k in probe.rows[0] else 99)
    with open(args.out / "conflicts.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(probe.rows)
    cmon = summary.get("collision_monitor", {})
    print(f"{args.family} seed {args.seed}: {summary['outcome']} ({summary.get('stop_code')}), progress "
          f"{summary['progress_to_goal']}, flight {summary['flight_time_s']} s, slowed {cmon.get('slowdowns')}, "
          f"stops {cmon.get('stops')}")
    depth = [r for r in probe.rows if r["source"] == "depth"]
    print(f"{len(probe.rows)} interventions, {len(depth)} on depth; the truth also intervenes on "
          f"{sum(1 for r in depth if r['truth_zone'])}")


if __name__ == "__main__":
    main()
