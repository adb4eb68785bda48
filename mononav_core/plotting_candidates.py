"""The zoomed inset of a replan's candidate paths around the vehicle (replay frames)."""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["draw_candidates_inset"]


def draw_candidates_inset(ax: Any, candidates: Sequence[ArrayLike], feasible: Any = None, chosen: Optional[int] = None, position_m: Any = None, yaw_rad: Optional[float] = None,
                          occupied_world_m: Any = None, margin_m: float = 0.6, size: float = 0.42, max_share: float = 0.3,
                          avoid_xy: Any = None) -> Any:
    """A zoomed inset of a replan's candidates around the vehicle, in the corner of ``ax`` (its
    limits already set; not the upper left, the legend's) that hides the fewest map cells and
    ``avoid_xy`` points (the path so far), then the farthest from the vehicle: at
    whole-map scale a receding-horizon planner's 1-2 m candidates are a few pixels. Returns the
    inset axes (remove it before the next frame), or None without candidates or when they
    already span more than ``max_share`` of the view."""
    if candidates is None or not len(candidates):
        return None
    cands = [np.asarray(c, dtype=float).reshape(-1, 3) for c in candidates]
    pts = np.vstack([c[:, :2] for c in cands] + ([np.asarray(position_m, dtype=float)[None, :2]] if position_m is not None else []))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return None
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    half = max(hi - lo) / 2
    centre = (lo + hi) / 2
    lo, hi = centre - half, centre + half
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    view = max(abs(x1 - x0), abs(y1 - y0))
    if 2 * half > max_share * view:
        return None
    here = ((centre[0] - x0) / (x1 - x0), (centre[1] - y0) / (y1 - y0))
    zoom = (np.array([lo[0] - x0, lo[1] - y0]) / (x1 - x0, y1 - y0), np.array([hi[0] - x0, hi[1] - y0]) / (x1 - x0, y1 - y0))
    occ_xy = np.asarray(occupied_world_m if occupied_world_m is not None else np.zeros((0, 3)), dtype=float).reshape(-1, 3)[:, :2]
    avoid = np.asarray(avoid_xy if avoid_xy is not None and len(avoid_xy) else np.zeros((0, 2)), dtype=float)
    hidden_by = np.vstack([occ_xy, avoid.reshape(-1, avoid.shape[-1])[:, :2]])
    frac = (hidden_by - (x0, y0)) / (x1 - x0, y1 - y0) if len(hidden_by) else np.zeros((0, 2))
    marked = [line for line in ax.lines if line.get_marker() not in (None, "None", "", " ") and 0 < len(line.get_xdata()) <= 2]
    # The start and goal markers (the goal, a star, counts twice: hiding it hides where the flight went).
    marks: Any = [np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float) for line in marked
             for _ in range(2 if line.get_marker() == "*" else 1)]
    marks = (np.vstack(marks) - (x0, y0)) / (x1 - x0, y1 - y0) if marks else np.zeros((0, 2))

    def inside(points: np.ndarray, c: Any, side: float) -> int:
        return int(np.sum(np.all((points >= c) & (points <= (c[0] + side, c[1] + side)), axis=1))) if len(points) else 0

    def cost(c: Any, side: float) -> tuple[Any, ...]:  # never over the zoomed region, the start or the goal; then the fewest cells and path points
        overlaps = bool(np.all(np.array(c) < zoom[1]) and np.all(np.array(c) + side > zoom[0]))
        return (int(overlaps), inside(marks, c, side), inside(frac, c, side),
                -((c[0] + side / 2 - here[0]) ** 2 + (c[1] + side / 2 - here[1]) ** 2))

    options: list[Any] = []
    c: Any
    for side in (size, 0.75 * size):  # a smaller inset when every corner of the large one hides something
        # Left: clear of the tick labels; top: room for the inset's title below the axes' own.
        for c in ((1 - side - 0.02, 0.02), (1 - side - 0.02, 1 - side - 0.06), (0.1, 0.02)):
            options.append((cost(c, side)[:2] + (side != size,) + cost(c, side)[2:], c, side))
    _, corner, size = min(options, key=lambda o: o[0])
    inset = ax.inset_axes([corner[0], corner[1], size, size])
    inset.set_zorder(10)
    occ = np.asarray(occupied_world_m if occupied_world_m is not None else np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    if len(occ):
        near = occ[np.all((occ[:, :2] >= lo) & (occ[:, :2] <= hi), axis=1)]
        if len(near):
            inset.scatter(near[:, 0], near[:, 1], c=near[:, 2], s=10, cmap="viridis", marker="s", linewidths=0, zorder=4)
    ok = np.asarray(feasible, dtype=bool) if feasible is not None else np.ones(len(cands), bool)
    for k, c in enumerate(cands):
        if k != chosen:
            inset.plot(c[:, 0], c[:, 1], "-", color="tab:green" if ok[k] else "tab:red", lw=1.2, alpha=0.85)
    if chosen is not None and 0 <= chosen < len(cands):
        inset.plot(cands[chosen][:, 0], cands[chosen][:, 1], "-", color="tab:blue", lw=3)
    if position_m is not None:
        p = np.asarray(position_m, dtype=float)
        inset.plot(p[0], p[1], "o", color="black", ms=4, zorder=5)
        if yaw_rad is not None:
            inset.arrow(p[0], p[1], 0.15 * half * np.cos(yaw_rad), 0.15 * half * np.sin(yaw_rad), width=0.01 * half,
                        color="black", zorder=5)
    inset.set_xlim(lo[0], hi[0])
    inset.set_ylim(lo[1], hi[1])
    inset.set_aspect("equal", adjustable="box")
    inset.tick_params(labelsize=6)
    inset.set_title(f"candidates, zoomed ({2 * half:.1f} m across): {int(ok.sum())}/{len(cands)} feasible", fontsize=7)
    inset.set_facecolor("white")
    ax.indicate_inset([lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]], inset, edgecolor="black", alpha=0.6)
    return inset
