"""Top-down pictures of a map with paths, start and goal (headless, matplotlib Agg).

``plot_run_top_down`` is a run's ``top_down.png``: the map's occupied cells coloured by height
(with its colour bar), the true walls and boxes where the vehicle knows them (the simulator's
world cut at flight height), the estimated and true paths, start, goal and its tolerance
circle, where each recovery began (numbered, with the stop it answered), where the run ended
and any collision, and the outcome with its stop code and reason in the title. The axes are
fitted to what matters (the paths, start, goal and its circle), not to every far map cell.
"""

from __future__ import annotations

import csv
import textwrap
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .summary import read_summary_key

__all__ = ["draw_top_down", "plot_top_down", "top_down_figure", "plot_run_top_down", "run_top_down_figure", "run_picture",
           "world_outline_segments", "draw_candidates_inset", "fit_extent", "plot_bench_report", "bench_report_figure"]

# One style for what the vehicle believed, what was true, and the world.
EST_STYLE = dict(color="tab:blue", ls="--", lw=1.6)
TRUE_STYLE = dict(color="tab:orange", ls="-", lw=2.0)
WORLD_STYLE = dict(color="0.15", lw=1.4)
NEARBY_MAP_M = 2.5  # top-down pictures show the map this far around the paths, start and goal
OUTCOME_COLOURS = {"goal_reached": "tab:green", "collision": "tab:red", "error": "tab:red", "stopped": "tab:purple",
                   "timeout": "0.3", "interrupted": "0.3"}


def _figure(size=(8, 8)):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size, dpi=100)
    return plt, fig, ax


def world_outline_segments(vertices_m, triangles, z_m: float) -> np.ndarray:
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


def fit_extent(points_xy: Sequence, margin_m: float = 1.0, min_size_m: float = 3.0):
    """(lo, hi) xy bounds of ``points_xy`` (any number of (N, 2) arrays) with a margin."""
    pts = np.vstack([np.asarray(p, dtype=float).reshape(-1, 2) for p in points_xy if p is not None and len(p)] or [np.zeros((1, 2))])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        pts = np.zeros((1, 2))
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    grow = np.maximum(min_size_m - (hi - lo), 0) / 2
    return lo - grow, hi + grow


def draw_top_down(
    ax,
    occupied_world_m: np.ndarray,
    paths: Optional[dict] = None,
    start_world_m=None,
    goal_world_m=None,
    max_points: int = 200_000,
    goal_tolerance_m: Optional[float] = None,
    world_segments: Optional[np.ndarray] = None,
    extent=None,
):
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

        ax.add_collection(LineCollection(np.asarray(world_segments), zorder=2, label="true walls and boxes", **WORLD_STYLE))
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

            ax.add_patch(mpatches.Circle(np.asarray(goal_world_m)[:2], goal_tolerance_m, fill=False, ls="--",
                                         color="tab:red", lw=1.2, zorder=4, label=f"goal tolerance {goal_tolerance_m:g} m"))
    if extent is not None:
        ax.set_xlim(extent[0][0], extent[1][0])
        ax.set_ylim(extent[0][1], extent[1][1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("world x (m, start heading)")
    ax.set_ylabel("world y (m, left)")
    ax.grid(True, alpha=0.3)
    return cells


def plot_top_down(path, occupied_world_m, paths=None, start_world_m=None, goal_world_m=None, title: str = "",
                  goal_tolerance_m: Optional[float] = None, world_segments=None, markers: Sequence[dict] = (),
                  fit: bool = True) -> Path:
    """Write a PNG of the map seen from above (see :func:`top_down_figure`)."""
    import matplotlib.pyplot as plt

    fig = top_down_figure(occupied_world_m, paths, start_world_m, goal_world_m, title, goal_tolerance_m, world_segments,
                          markers, fit)
    fig.savefig(path, format="png")
    plt.close(fig)
    return Path(path)


def top_down_figure(occupied_world_m, paths=None, start_world_m=None, goal_world_m=None, title: str = "",
                    goal_tolerance_m: Optional[float] = None, world_segments=None, markers: Sequence[dict] = (),
                    fit: bool = True):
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
            ax.annotate(m["text"], xy[:2], xytext=(6, 6), textcoords="offset points", fontsize=9, weight="bold",
                        color=m.get("color", "tab:purple"), zorder=7)
    if cells is not None:
        fig.colorbar(cells, cax=ax.inset_axes([1.01, 0.0, 0.015, 1.0]), label="map cell height z (m)")
    if title:
        ax.set_title(title, fontsize=10, loc="left")
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8, frameon=False)
    return fig


def _steps_track(steps_csv: Optional[Path]):
    """(times, xy) of the step log (true position where known, else the estimate), or None."""
    if steps_csv is None or not Path(steps_csv).is_file():
        return None
    times, xy = [], []
    try:
        with open(steps_csv, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                try:
                    t = float(row["time_s"])
                    x, y = (float(row["true_x_m"]), float(row["true_y_m"])) if row.get("true_x_m") else (
                        float(row["x_m"]), float(row["y_m"]))
                except (KeyError, TypeError, ValueError):
                    continue
                if np.isfinite([t, x, y]).all():
                    times.append(t)
                    xy.append((x, y))
    except (OSError, csv.Error, UnicodeDecodeError):
        return None
    return (np.array(times), np.array(xy)) if times else None


def _at_time(track, t: float) -> Optional[np.ndarray]:
    times, xy = track
    k = int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))
    return xy[k]


def _value(x):
    return getattr(x, "value", x)


def plot_run_top_down(path, run, result, steps_csv: Optional[Path] = None) -> Path:
    """A run's ``top_down.png`` (see the module doc). ``result``: the run's typed summary (or its
    dict); ``steps_csv``: the step log, for where each recovery began."""
    return plot_top_down(path, **run_picture(run, result, steps_csv))


def run_top_down_figure(run, result, steps_csv: Optional[Path] = None):
    """The figure :func:`plot_run_top_down` writes (for tests and notebooks)."""
    return top_down_figure(**run_picture(run, result, steps_csv))


def run_picture(run, result, steps_csv: Optional[Path] = None) -> dict:
    """The arguments of :func:`top_down_figure` for a finished run."""
    summary = result if isinstance(result, dict) else (result.to_dict() if hasattr(result, "to_dict") else vars(result))
    paths = {"estimated path": np.array(run.path_estimated).reshape(-1, 3)}
    if run.path_true:
        paths["true path"] = np.array(run.path_true).reshape(-1, 3)
    start = run.path_true[0] if run.path_true else (run.path_estimated[0] if run.path_estimated else None)
    tolerance = getattr(getattr(run.config, "run", None), "goal_tolerance_m", None)
    world = getattr(run.components.vehicle, "world", None)
    segments = None
    if getattr(world, "vertices_m", None) is not None and getattr(world, "triangles", None) is not None:
        flown = paths.get("true path", paths["estimated path"])
        z = float(np.median(flown[:, 2])) if len(flown) else 1.0
        segments = world_outline_segments(world.vertices_m, world.triangles, z)
    markers = []
    track = _steps_track(steps_csv)
    for i, entry in enumerate(summary.get("recovery_log") or [], start=1):
        t = entry.get("time_s")
        if track is None or t is None:
            continue
        markers.append({"xy": _at_time(track, float(t)), "marker": "^", "color": "tab:purple", "text": str(i),
                        "label": f"{i}: stop [{entry.get('stop_code')}] -> recovery {entry.get('recovery')}"
                                  + (" (rejected)" if entry.get("rejected") else "")})
    outcome = str(_value(summary.get("outcome")))
    final = paths.get("true path", paths["estimated path"])
    if len(final):
        markers.append({"xy": final[-1, :2], "marker": "s", "color": OUTCOME_COLOURS.get(outcome, "0.3"), "ms": 9,
                        "label": f"end: {outcome}"})
    hit = summary.get("collision_point_world_m")
    if hit is not None:
        markers.append({"xy": np.asarray(hit, dtype=float)[:2], "marker": "X", "color": "tab:red", "ms": 13,
                        "label": "collision"})
    code = summary.get("stop_code")
    head = f"{outcome}" + (f" [{_value(code)}]" if code else "") + (f": {summary.get('reason')}" if summary.get("reason") else "")
    figures = [f"progress {summary['progress_to_goal']:.2f}" if isinstance(summary.get("progress_to_goal"), (int, float)) else None,
               f"flown {summary['distance_m']:.1f} m" if isinstance(summary.get("distance_m"), (int, float)) else None,
               f"{summary['sim_time_s']:.1f} s" if isinstance(summary.get("sim_time_s"), (int, float)) else None,
               f"{summary.get('replans')} replans" if summary.get("replans") is not None else None,
               f"{len(summary.get('recovery_log') or [])} recoveries",
               f"min true clearance {clearance:.2f} m" if isinstance(clearance := read_summary_key(summary, "min_true_clearance_m"), (int, float)) else None]
    title = "\n".join(textwrap.wrap(head, 110)[:3]) + "\n" + ", ".join(f for f in figures if f)
    return dict(occupied_world_m=run.components.map.occupied_points(), paths=paths, start_world_m=start,
                goal_world_m=run.goal_world_m, title=title,
                goal_tolerance_m=tolerance if run.goal_world_m is not None else None,
                world_segments=segments, markers=markers)


def draw_candidates_inset(ax, candidates, feasible=None, chosen: Optional[int] = None, position_m=None, yaw_rad=None,
                          occupied_world_m=None, margin_m: float = 0.6, size: float = 0.42, max_share: float = 0.3,
                          avoid_xy=None):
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
    marks = [np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float) for line in marked
             for _ in range(2 if line.get_marker() == "*" else 1)]
    marks = (np.vstack(marks) - (x0, y0)) / (x1 - x0, y1 - y0) if marks else np.zeros((0, 2))

    def inside(points, c, side):
        return int(np.sum(np.all((points >= c) & (points <= (c[0] + side, c[1] + side)), axis=1))) if len(points) else 0

    def cost(c, side):  # never over the zoomed region, the start or the goal; then the fewest cells and path points
        overlaps = bool(np.all(np.array(c) < zoom[1]) and np.all(np.array(c) + side > zoom[0]))
        return (int(overlaps), inside(marks, c, side), inside(frac, c, side),
                -((c[0] + side / 2 - here[0]) ** 2 + (c[1] + side / 2 - here[1]) ** 2))

    options = []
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


def _k_of_n(entry: Optional[dict], n: int) -> str:
    return f"{entry['count']}/{n}" if entry and entry.get("count") is not None else ""


def plot_bench_report(report: dict, path) -> Optional[Path]:
    """Write ``report.png`` (see :func:`bench_report_figure`); None when there is nothing to plot."""
    import matplotlib.pyplot as plt

    fig = bench_report_figure(report)
    if fig is None:
        return None
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def bench_report_figure(report: dict):
    """``report.png`` of a benchmark: per case and variant, the goal rate and the collision rate
    (Wilson 95 % intervals, each bar labelled k/n), the outcome mix per variant (navigable
    cases, with n), the progress of every episode per variant, and the dead-end cases' correct
    stops (k/n) when the suite has any. None when there is nothing to plot."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    nav, dead = report.get("navigable"), report.get("dead_end")
    if not nav and not dead:
        return None
    variants = report["variants"]
    width = 0.8 / max(len(variants), 1)
    colours = {v: plt.cm.tab10(i % 10) for i, v in enumerate(variants)}

    def bars(ax, rows, key, title, cases):
        get = {(r["variant"], r["case"]): r for r in rows}
        x = np.arange(len(cases))
        for i, v in enumerate(variants):
            offs = x + (i - (len(variants) - 1) / 2) * width
            for j, c in enumerate(cases):
                r = get.get((v, c))
                if r is None or r.get(key, {}).get("rate") is None:
                    continue
                e = r[key]
                lo, hi = (e["ci95"][0], e["ci95"][1]) if e.get("ci95") and e["ci95"][0] is not None else (e["rate"], e["rate"])
                ax.bar(offs[j], e["rate"], width, color=colours[v], label=v if j == 0 else None,
                       yerr=[[max(e["rate"] - lo, 0)], [max(hi - e["rate"], 0)]], capsize=2, ecolor="0.3")
                ax.text(offs[j], min(hi, 1.0) + 0.02, _k_of_n(e, r["episodes"]), ha="center", va="bottom", fontsize=7,
                        rotation=90 if len(variants) * len(cases) > 12 else 0)
        ax.set_xticks(x)
        ax.set_xticklabels(cases, rotation=25, ha="right", fontsize=8)
        ax.set_ylim(0, 1.22)
        ax.set_yticks(np.linspace(0, 1, 6))
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)

    panels = (3 + (1 if report.get("_progress_by_variant") else 0) if nav else 0) + (1 if dead else 0)
    cols = 2
    rowsn = int(np.ceil(panels / cols))
    n_cases = max(len(report["cases"]), 1)
    fig, axes = plt.subplots(rowsn, cols, figsize=(max(12.0, 1.3 * n_cases * max(len(variants), 1) / 2 + 6), 4.6 * rowsn),
                             squeeze=False, layout="constrained")
    flat = list(axes.ravel())
    if nav:
        cases = [c for c in report["cases"] if any(r["case"] == c for r in nav["rows"])]
        bars(flat.pop(0), nav["rows"], "goal", "goal rate per case (Wilson 95 %; label: goals / episodes)", cases)
        bars(flat.pop(0), nav["rows"], "collision", "collision rate per case (Wilson 95 %; label: collisions / episodes)", cases)
        ax = flat.pop(0)
        totals = {r["variant"]: r for r in nav["rows"] if r["case"] == "all"}
        names = [("goal", "goal reached", "tab:green"), ("collision", "collision", "tab:red"), ("stop", "stopped", "tab:purple"),
                 ("timeout", "timeout", "0.6"), ("error", "error", "black")]
        bottom = np.zeros(len(variants))
        for key, label, colour in names:
            share = np.array([(totals.get(v, {}).get(key) or {}).get("rate") or 0.0 for v in variants])
            ax.bar(np.arange(len(variants)), share, 0.6, bottom=bottom, color=colour, label=label)
            bottom += share
        for i, v in enumerate(variants):
            ax.text(i, 1.02, f"n={totals.get(v, {}).get('episodes', 0)}", ha="center", fontsize=8)
        ax.set_xticks(np.arange(len(variants)))
        ax.set_xticklabels(variants, rotation=25, ha="right", fontsize=8)
        ax.set_ylim(0, 1.12)
        ax.set_title("outcomes per variant, navigable cases (share of episodes)", fontsize=10)
        ax.legend(fontsize=7, loc="lower right")
        data = report.get("_progress_by_variant") or {}
        if data:
            ax = flat.pop(0)
            dist = [data.get(v, []) for v in variants]
            ax.boxplot([d if d else [np.nan] for d in dist], showfliers=False)
            rng = np.random.default_rng(0)
            for i, d in enumerate(dist, 1):
                ax.scatter(i + rng.uniform(-0.15, 0.15, len(d)), d, s=8, alpha=0.6, color=colours[variants[i - 1]])
            ax.set_xticks(range(1, len(variants) + 1))
            ax.set_xticklabels([f"{v}\nn={len(d)}" for v, d in zip(variants, dist)], rotation=25, ha="right", fontsize=8)
            ax.set_ylim(-0.05, 1.05)
            ax.set_title("progress to goal per episode, navigable cases (box: quartiles)", fontsize=10)
            ax.grid(axis="y", alpha=0.3)
    if dead:
        cases = [c for c in report["cases"] if any(r["case"] == c for r in dead["rows"])]
        bars(flat.pop(0), dead["rows"], "correct_stop", "dead ends: correct stop without collision (label: k / episodes)", cases)
    for ax in flat:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside upper right", fontsize=8, title="variant", title_fontsize=8)
    fig.suptitle(f"{report.get('suite') or 'benchmark'}: {report.get('episodes')} episodes", fontsize=11)
    return fig
