"""Top-down pictures of a map with paths, start and goal (headless, matplotlib Agg).

``plot_run_top_down`` is a run's ``top_down.png``: the map's occupied cells coloured by height
(with its colour bar), the true walls and boxes where the vehicle knows them (the simulator's
world cut at flight height), the estimated and true paths, start, goal and its tolerance
circle, where each recovery began (numbered, with the stop it answered), where the run ended
and any collision, and the outcome with its stop code and reason in the title. The axes are
fitted to what matters (the paths, start, goal and its circle), not to every far map cell.

This module is the public entry point; the code lives in one module per picture:
``plotting_top_down`` (the map from above), ``plotting_run`` (a run's ``top_down.png``),
``plotting_candidates`` (the candidates inset of replay frames) and ``plotting_bench`` (a
benchmark's ``report.png``).
"""

from __future__ import annotations

from .plotting_bench import bench_report_figure, plot_bench_report
from .plotting_candidates import draw_candidates_inset
from .plotting_run import OUTCOME_COLOURS, plot_run_top_down, run_picture, run_top_down_figure  # noqa: F401
from .plotting_top_down import (EST_STYLE, NEARBY_MAP_M, TRUE_STYLE, WORLD_STYLE, draw_top_down,  # noqa: F401
                                fit_extent, plot_top_down, top_down_figure, world_outline_segments)

__all__ = ["draw_top_down", "plot_top_down", "top_down_figure", "plot_run_top_down", "run_top_down_figure", "run_picture",
           "world_outline_segments", "draw_candidates_inset", "fit_extent", "plot_bench_report", "bench_report_figure"]
