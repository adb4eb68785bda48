"""Top-down pictures of a map with paths, start and goal (headless, matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np

__all__ = ["draw_top_down", "plot_top_down"]


def _figure(size=(8, 8)):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size, dpi=100)
    return plt, fig, ax


def draw_top_down(
    ax,
    occupied_world_m: np.ndarray,
    paths: Optional[dict] = None,
    start_world_m=None,
    goal_world_m=None,
    max_points: int = 200_000,
):
    """Draw occupied cells (coloured by height), named paths, start and goal on ``ax``."""
    occ = np.asarray(occupied_world_m, dtype=float).reshape(-1, 3)
    if len(occ) > max_points:  # thin for drawing only
        occ = occ[np.random.default_rng(0).choice(len(occ), max_points, replace=False)]
    if len(occ):
        ax.scatter(occ[:, 0], occ[:, 1], c=occ[:, 2], s=3, cmap="viridis", marker="s", linewidths=0, label="occupied")
    styles = ["-", "--", ":", "-."]
    for i, (name, path) in enumerate((paths or {}).items()):
        p = np.asarray(path, dtype=float).reshape(-1, 3)
        if len(p):
            ax.plot(p[:, 0], p[:, 1], styles[i % len(styles)], lw=1.5, label=name)
    if start_world_m is not None:
        ax.plot(start_world_m[0], start_world_m[1], "go", ms=8, label="start")
    if goal_world_m is not None:
        ax.plot(goal_world_m[0], goal_world_m[1], "r*", ms=14, label="goal")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("world x (m, start heading)")
    ax.set_ylabel("world y (m, left)")
    ax.grid(True, alpha=0.3)


def plot_top_down(path, occupied_world_m, paths=None, start_world_m=None, goal_world_m=None, title: str = "") -> Path:
    """Write a PNG of the map seen from above."""
    plt, fig, ax = _figure()
    draw_top_down(ax, occupied_world_m, paths, start_world_m, goal_world_m)
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8, markerscale=1)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
