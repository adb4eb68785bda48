"""The map seen from above: cells by height, paths, start, goal and its circle, true walls, fitted axes."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["EST_STYLE", "TRUE_STYLE", "WORLD_STYLE", "NEARBY_MAP_M", "world_outline_segments", "fit_extent",
           "draw_top_down", "plot_top_down", "top_down_figure"]


# One style for what the vehicle believed, what was true, and the world.
EST_STYLE = dict(color="tab:blue", ls="--", lw=1.6)
TRUE_STYLE = dict(color="tab:orange", ls="-", lw=2.0)
WORLD_STYLE = dict(color="0.15", lw=1.4)
NEARBY_MAP_M = 2.5  # top-down pictures show the map this far around the paths, start and goal


def world_outline_segments(vertices_m: ArrayLike, triangles: ArrayLike, z_m: float) -> np.ndarray:
    """(K, 2, 2) xy segments where the plane z = ``z_m`` cuts the mesh: the true outline of
    walls and boxes at that height (floor and ceiling do not reach it)."""
    v = np.asarray(vertices_m, dtype=float).reshape(-1, 3)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if not len(v) or not len(t):
        return np.zeros((0, 2, 2))
    d = v[:, 2] - float(z_m)
    d = np.where(d == 0.0, 1e-9, d)  # a vertex on the plane counts as above it
    out = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        da, db = d[t[:, a]], d[t[:, b]]
        crosses = (da * db) < 0
        s = np.full(len(t), np.nan)
        s[crosses] = da[crosses] / (da[crosses] - db[crosses])
        p = v[t[:, a], :2] + s[:, None] * (v[t[:, b], :2] - v[t[:, a], :2])
        out.append(p)
    pts = np.stack(out, axis=1)  # (M, 3 edges, 2): two of the three are finite on a cut triangle
    finite = np.isfinite(pts[..., 0])
    cut = finite.sum(axis=1) == 2
    seg = np.array([pts[i][finite[i]] for i in np.flatnonzero(cut)]).reshape(-1, 2, 2)
    return seg


def fit_extent(points_xy: Sequence[Any], margin_m: float = 1.0, min_size_m: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) xy bounds of ``points_xy`` (any number of (N, 2) arrays) with a margin."""
    pts = np.vstack([np.asarray(p, dtype=float).reshape(-1, 2) for p in points_xy if p is not None and len(p)] or [np.zeros((1, 2))])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        pts = np.zeros((1, 2))
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    grow = np.maximum(min_size_m - (hi - lo), 0) / 2
    return lo - grow, hi + grow


def draw_top_down(
    ax: Any,
    occupied_world_m: np.ndarray,
    paths: Optional[dict[str, Any]] = None,
    start_world_m: Any = None,
    goal_world_m: Any = None,
    max_points: int = 200_000,
    goal_tolerance_m: Optional[float] = None,
    world_segments: Optional[np.ndarray] = None,
    extent: Optional[tuple[np.ndarray, np.ndarray]] = None,
) -> Any:
    """Draw occupied cells (coloured by height), named paths, start and goal on ``ax``; returns
    the scatter of the cells (for a colour bar) or None. ``extent`` (lo, hi): only cells inside
    it are drawn and the axes are set to it."""
    occ = np.asarray(occupied_world_m, dtype=float).reshape(-1, 3)
    if extent is not None and len(occ):
        lo, hi = extent
        inside = np.all((occ[:, :2] >= np.asarray(lo) - 0.5) & (occ[:, :2] <= np.asarray(hi) + 0.5), axis=1)
        occ = occ[inside]
    if len(occ) > max_points:  # thin for drawing only
        occ = occ[np.random.default_rng(0).choice(len(occ), max_points, replace=False)]
    cells = None
    if len(occ):
        cells = ax.scatter(occ[:, 0], occ[:, 1], c=occ[:, 2], s=3, cmap="viridis", marker="s", linewidths=0,
                           label="map: occupied cells", zorder=1)
    if world_segments is not None and len(world_segments):
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(np.asarray(world_segments), zorder=2,  # type: ignore[arg-type]  # matplotlib's stubs want a Sequence; a (K, 2, 2) array is what it draws
                                         label="true walls and boxes", **WORLD_STYLE))
    styles = ["-", "--", ":", "-."]
    for i, (name, path) in enumerate((paths or {}).items()):
        p = np.asarray(path, dtype=float).reshape(-1, 3)
        if not len(p):
            continue
        style = TRUE_STYLE if "true" in name else (EST_STYLE if "estimated" in name else dict(ls=styles[i % len(styles)], lw=1.5))
        ax.plot(p[:, 0], p[:, 1], label=name, zorder=3, **style)
    if start_world_m is not None:
        ax.plot(start_world_m[0], start_world_m[1], "o", color="tab:green", mec="black", ms=9, label="start", zorder=5)
    if goal_world_m is not None:
        ax.plot(goal_world_m[0], goal_world_m[1], "*", color="tab:red", mec="black", ms=15, label="goal", zorder=5)
        if goal_tolerance_m:
            import matplotlib.patches as mpatches

            ax.add_patch(mpatches.Circle(np.asarray(goal_world_m)[:2], goal_tolerance_m,  # type: ignore[arg-type]  # matplotlib's stubs: a tuple; an xy array works
                                         fill=False, ls="--", color="tab:red", lw=1.2, zorder=4, label=f"goal tolerance {goal_tolerance_m:g} m"))
    if extent is not None:
        ax.set_xlim(extent[0][0], extent[1][0])
        ax.set_ylim(extent[0][1], extent[1][1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("world x (m, start heading)")
    ax.set_ylabel("world y (m, left)")
    ax.grid(True, alpha=0.3)
    return cells


def plot_top_down(path: str | os.PathLike[str], occupied_world_m: Any, paths: Optional[dict[str, Any]] = None, start_world_m: Any = None, goal_world_m: Any = None, title: str = "",
                  goal_tolerance_m: Optional[float] = None, world_segments: Optional[np.ndarray] = None, markers: Sequence[dict[str, Any]] = (),
                  fit: bool = True) -> Path:
    """Write a PNG of the map seen from above (see :func:`top_down_figure`)."""
    import matplotlib.pyplot as plt

    fig = top_down_figure(occupied_world_m, paths, start_world_m, goal_world_m, title, goal_tolerance_m, world_segments,
                          markers, fit)
    fig.savefig(path, format="png")
    plt.close(fig)
    return Path(path)


def top_down_figure(occupied_world_m: Any, paths: Optional[dict[str, Any]] = None, start_world_m: Any = None, goal_world_m: Any = None, title: str = "",
                    goal_tolerance_m: Optional[float] = None, world_segments: Optional[np.ndarray] = None, markers: Sequence[dict[str, Any]] = (),
                    fit: bool = True) -> Any:
    """The map seen from above as a matplotlib figure. ``markers``: dicts with ``xy``, ``label``
    and optional ``marker``, ``color``, ``text`` (drawn beside it). With ``fit`` the axes hold the
    paths, start, goal (and its circle) and markers with a margin; the figure takes their shape."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    extent = None
    if fit:
        key = [np.asarray(p, dtype=float).reshape(-1, 3)[:, :2] for p in (paths or {}).values()]
        key += [np.asarray(m["xy"], dtype=float).reshape(1, 2) for m in markers]
        for p, r in ((start_world_m, 0.0), (goal_world_m, goal_tolerance_m or 0.0)):
            if p is not None:
                c = np.asarray(p, dtype=float)[:2]
                key.append(np.array([c - r, c + r]))
        occ = np.asarray(occupied_world_m, dtype=float).reshape(-1, 3)[:, :2]
        occ = occ[np.all(np.isfinite(occ), axis=1)]
        if not any(len(k) for k in key):
            key = [occ]
        lo, hi = fit_extent(key, margin_m=0.8)
        # The map near the paths (what the vehicle flew past) is shown, far cells are not, and
        # the canvas ends where the nearby cells end (no empty half beyond the walls).
        reach = NEARBY_MAP_M - 0.8
        near = occ[np.all((occ >= lo - reach) & (occ <= hi + reach), axis=1)] if len(occ) else occ
        if len(near):
            lo = np.minimum(lo, near.min(axis=0) - 0.3)
            hi = np.maximum(hi, near.max(axis=0) + 0.3)
        extent = (lo, hi)
    width_m, height_m = (extent[1] - extent[0]) if extent is not None else (10.0, 10.0)
    axes_w = 10.0
    axes_h = float(np.clip(axes_w * height_m / max(width_m, 1e-6), 2.5, 9.0))
    fig, ax = plt.subplots(figsize=(axes_w + 1.8, axes_h + 1.6), dpi=100, layout="constrained")
    cells = draw_top_down(ax, occupied_world_m, paths, start_world_m, goal_world_m, goal_tolerance_m=goal_tolerance_m,
                          world_segments=world_segments, extent=extent)
    ax.set_aspect("equal", adjustable="box")  # the figure already has the extent's shape
    for m in markers:
        xy = np.asarray(m["xy"], dtype=float)
        ax.plot(xy[0], xy[1], m.get("marker", "^"), color=m.get("color", "tab:purple"), mec="black", ms=m.get("ms", 10),
                label=m.get("label"), zorder=6, ls="none")
        if m.get("text"):
            ax.annotate(m["text"], xy[:2], xytext=(6, 6), textcoords="offset points", fontsize=9, weight="bold",  # type: ignore[arg-type]  # matplotlib's stubs: xy a tuple; an array works
                        color=m.get("color", "tab:purple"), zorder=7)
    if cells is not None:
        fig.colorbar(cells, cax=ax.inset_axes((1.01, 0.0, 0.015, 1.0)), label="map cell height z (m)")
    if title:
        ax.set_title(title, fontsize=10, loc="left")
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8, frameon=False)
    return fig
