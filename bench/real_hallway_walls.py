"""The real demo hallway's walls as a reconstruction sees them: width and planarity.

The hallway of ``../shared/datasets/mononav-demo-hallway`` is 2.5 m wide (the paper's hallways;
docs/perception.md). After ``mononav reconstruct`` this script fits the two side walls of the
straight first segment (before the left turn) in the map's surface points and prints the
width between them and how far the points scatter about each wall (a flat wall gives a small
scatter; a depth whose scale drifts frame to frame gives a thick, bent one).

    mononav reconstruct ../shared/datasets/mononav-demo-hallway --set 'depth={type: compact}' --output runs/demo-compact
    python bench/real_hallway_walls.py runs/demo-compact ../shared/datasets/mononav-demo-hallway

Frames: the map is in MonoNav's world frame (FLU: x forward along the first heading, y left,
z up; docs/conventions.md); the dataset's poses are "right, down, forward" (its README), so a
camera position (x, y, z) there is (z, -x, -y) here, and the floor is near z = 0 with the camera
about 1 m above it. The walls are taken in a band of heights 0.3-1.7 m, over the forward range
where the camera flew straight (``--x-range``), on each side of the camera's path; each wall is
the densest 5 cm row of points on its side, refined by a least-squares line y = a + b x through
the points within 0.3 m of it (the heading need not be exactly +x).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

KNOWN_WIDTH_M = 2.5


def camera_path(dataset: Path) -> np.ndarray:
    poses = sorted((dataset / "crazyflie-poses").glob("*.pose.txt"))
    if not poses:
        raise SystemExit(f"{dataset}: no crazyflie-poses/*.pose.txt (expected the MonoNav layout)")
    rdf = np.array([np.loadtxt(p).reshape(4, 4)[:3, 3] for p in poses])
    return np.column_stack([rdf[:, 2], -rdf[:, 0], -rdf[:, 1]])  # RDF -> FLU


def fit_wall(points_yx: np.ndarray, side: str, path_y: float, bin_m: float = 0.05, band_m: float = 0.3) -> dict:
    """points_yx: (lateral y, forward x) pairs; left is +y."""
    y = points_yx[:, 0]
    keep = y > path_y + 0.2 if side == "left" else y < path_y - 0.2
    pts = points_yx[keep]
    if len(pts) < 50:
        return {"side": side, "points": int(len(pts)), "found": False}
    edges = np.arange(pts[:, 0].min(), pts[:, 0].max() + bin_m, bin_m)
    counts, edges = np.histogram(pts[:, 0], bins=edges)
    peak = 0.5 * (edges[counts.argmax()] + edges[counts.argmax() + 1])
    near = pts[np.abs(pts[:, 0] - peak) < band_m]
    a_mat = np.column_stack([np.ones(len(near)), near[:, 1]])
    coef, *_ = np.linalg.lstsq(a_mat, near[:, 0], rcond=None)
    residual = near[:, 0] - a_mat @ coef
    return {"side": side, "found": True, "points": int(len(near)), "offset_m": float(coef[0]), "slope": float(coef[1]),
            "rms_m": float(np.sqrt(np.mean(residual ** 2))),
            "spread_m": float(np.percentile(residual, 90) - np.percentile(residual, 10))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reconstruction", help="the output folder of mononav reconstruct (holds map_surface.ply)")
    ap.add_argument("dataset", help="the dataset it was made from (for the camera path)")
    ap.add_argument("--x-range", default="0.5,3.8", help="forward range of the straight segment, metres (default 0.5,3.8: the turn starts near 4.5)")
    args = ap.parse_args(argv)
    ply = Path(args.reconstruction) / "map_surface.ply"
    if not ply.is_file():
        print(f"{ply}: missing; run mononav reconstruct first", file=sys.stderr)
        return 2
    try:
        x0, x1 = (float(v) for v in args.x_range.split(","))
    except ValueError:
        print(f"--x-range: expected two numbers 'A,B', got {args.x_range!r}", file=sys.stderr)
        return 2
    from mononav_core.open3d_loader import import_open3d

    o3d = import_open3d()
    pts = np.asarray(o3d.io.read_point_cloud(str(ply)).points)
    path = camera_path(Path(args.dataset))
    on_segment = (path[:, 0] >= x0) & (path[:, 0] <= x1)
    path_y = float(np.median(path[on_segment, 1])) if on_segment.any() else 0.0
    sel = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 2] >= 0.3) & (pts[:, 2] <= 1.7)
    yx = pts[sel][:, [1, 0]]
    walls = [fit_wall(yx, "left", path_y), fit_wall(yx, "right", path_y)]
    result = {"reconstruction": str(args.reconstruction), "surface_points": int(len(pts)), "points_in_band": int(sel.sum()),
              "x_range_m": [x0, x1], "walls": walls, "known_width_m": KNOWN_WIDTH_M}
    if all(w["found"] for w in walls):
        xm = 0.5 * (x0 + x1)
        left, right = walls
        width = (left["offset_m"] + left["slope"] * xm) - (right["offset_m"] + right["slope"] * xm)
        result["width_m"] = float(width)
        result["width_error_m"] = float(width - KNOWN_WIDTH_M)
        result["walls_angle_deg"] = float(np.degrees(np.arctan(left["slope"]) - np.arctan(right["slope"])))
    print(json.dumps(result, indent=1))
    if "width_m" in result:
        print(f"width {result['width_m']:.2f} m (known {KNOWN_WIDTH_M} m, error {result['width_error_m']:+.2f} m); "
              f"wall scatter rms left {walls[0]['rms_m']:.3f} m, right {walls[1]['rms_m']:.3f} m; "
              f"angle between walls {result['walls_angle_deg']:.1f} deg")
    else:
        print("walls not found on both sides (too few surface points in the band)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
