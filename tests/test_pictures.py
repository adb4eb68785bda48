"""The pictures answer "what happened and why" (issue 26 item 7): top_down.png, the replay's
zoomed candidates, report.png, and `mononav primitives` for the default (horizon) planner.

Each test reads the matplotlib figure the picture is saved from (its titles, legend entries,
axes limits, texts), not pixels."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mononav_core.plotting import (bench_report_figure, draw_candidates_inset, plot_run_top_down, run_top_down_figure,
                                   world_outline_segments)


def _box(cx, cy, sx, sy, h):
    corners = np.array([[x, y, z] for x in (cx - sx / 2, cx + sx / 2) for y in (cy - sy / 2, cy + sy / 2) for z in (0.0, h)])
    faces = []
    for axis in range(3):
        for side in (0, 1):
            a, b, c, d = [i for i, p in enumerate(corners) if (p[axis] > corners[:, axis].mean()) == bool(side)]
            faces += [[a, b, d], [a, d, c]]
    return corners, np.array(faces)


def test_the_world_outline_is_the_box_cut_at_flight_height():
    v, t = _box(6.0, 0.85, 0.6, 0.8, 1.2)
    seg = world_outline_segments(v, t, 1.0)
    assert len(seg) == 8  # each of the 4 side faces is two triangles, each cut once
    xy = seg.reshape(-1, 2)
    assert np.allclose(xy.min(axis=0), [5.7, 0.45]) and np.allclose(xy.max(axis=0), [6.3, 1.25])
    assert len(world_outline_segments(v, t, 1.5)) == 0  # above the box: nothing


def _run(tmp_path, far_cell_x=60.0):
    """A stopped run: a wall ahead, two recoveries, the goal behind the wall, one far map cell."""
    xs = np.linspace(0, 6, 61)
    est = np.column_stack([xs, 0.05 * np.sin(xs), np.full_like(xs, 1.0)])
    true = np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, 1.0)])
    steps = tmp_path / "steps.csv"
    steps.write_text("step,time_s,x_m,y_m,z_m,yaw_rad,true_x_m,true_y_m,true_z_m,true_yaw_rad\n" + "".join(
        f"{i},{0.5 * i},{e[0]},{e[1]},1.0,0,{t[0]},{t[1]},1.0,0\n" for i, (e, t) in enumerate(zip(est, true))))
    wall_v, wall_t = _box(7.0, 0.0, 0.1, 2.4, 2.0)
    cells = np.vstack([np.column_stack([np.full(50, 6.95), np.linspace(-1.2, 1.2, 50), np.linspace(0.2, 1.8, 50)]),
                       [[far_cell_x, 0.0, 1.0]]])
    run = SimpleNamespace(
        path_estimated=list(est), path_true=list(true), goal_world_m=np.array([10.0, 0.0, 1.0]),
        config=SimpleNamespace(run=SimpleNamespace(goal_tolerance_m=1.0)),
        components=SimpleNamespace(vehicle=SimpleNamespace(world=SimpleNamespace(vertices_m=wall_v, triangles=wall_t)),
                                   map=SimpleNamespace(occupied_points=lambda: cells)))
    summary = {"outcome": "stopped", "stop_code": "recoveries_exhausted", "reason": "no feasible segment: all 14 come "
               "closer than 0.5 m", "progress_to_goal": 0.6, "distance_m": 6.0, "sim_time_s": 30.0, "replans": 12,
               "min_true_clearance_m": 0.52, "collision_point_world_m": None,
               "recovery_log": [{"recovery": "yaw-scan", "stop_code": "no_valid_path", "time_s": 20.0},
                                {"recovery": "back-off", "stop_code": "no_valid_path", "time_s": 25.0}]}
    return run, summary, steps


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_top_down_says_why_the_run_ended(tmp_path):
    import matplotlib.pyplot as plt

    run, summary, steps = _run(tmp_path)
    fig = run_top_down_figure(run, summary, steps)
    ax = fig.axes[0]
    assert ax.get_title(loc="left").startswith("stopped [recoveries_exhausted]: no feasible segment")
    assert "2 recoveries" in ax.get_title(loc="left")
    labels = _legend_labels(fig)
    for words in ("true walls and boxes", "goal tolerance 1 m", "1: stop [no_valid_path] -> recovery yaw-scan",
                  "2: stop [no_valid_path] -> recovery back-off", "end: stopped", "true path", "estimated path"):
        assert any(words in label for label in labels), (words, labels)
    assert any(a.get_ylabel() == "map cell height z (m)" for a in fig.axes + ax.child_axes), "no colour bar for the height"
    # Fitted to what matters: the far map cell at x = 60 m does not stretch the view.
    lo, hi = ax.get_xlim()
    assert lo < 0 and 11 <= hi < 14, (lo, hi)
    # The recovery markers sit where the vehicle was at their time (steps.csv: x = t / 5).
    texts = {t.get_text(): t.xy for t in ax.texts}
    assert np.allclose(texts["1"], (4.0, 0.0), atol=0.11) and np.allclose(texts["2"], (5.0, 0.0), atol=0.11)
    plt.close(fig)
    out = plot_run_top_down(tmp_path / "top_down.png", run, summary, steps)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_top_down_without_a_world_or_goal_still_draws(tmp_path):
    import matplotlib.pyplot as plt

    run, summary, steps = _run(tmp_path)
    run.components.vehicle = SimpleNamespace()  # a robot: no true world
    run.goal_world_m = None
    fig = run_top_down_figure(run, summary, None)
    labels = _legend_labels(fig)
    assert not any("true walls" in label or "goal" in label for label in labels), labels
    plt.close(fig)


def test_the_replay_inset_zooms_on_the_candidates():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    ax.set_xlim(-2, 18)
    ax.set_ylim(-10, 10)
    t = np.linspace(0, 1, 11)[:, None]
    cands = [np.hstack([5 + 0.5 * t, 0.3 * k * t ** 2, np.ones_like(t)]) for k in range(-3, 4)]
    inset = draw_candidates_inset(ax, cands, [True] * 6 + [False], 3, np.array([5.0, 0.0, 1.0]), 0.0)
    assert inset is not None
    (x0, x1), (y0, y1) = inset.get_xlim(), inset.get_ylim()
    assert x1 - x0 <= 3.01 and x0 < 5 < 5.5 < x1 and y0 < -0.9 and y1 > 0.9  # a 20 m view becomes 3 m
    assert "6/7 feasible" in inset.get_title()
    ax.set_xlim(4.8, 5.7)  # candidates already fill the view: no inset
    ax.set_ylim(-0.5, 0.5)
    assert draw_candidates_inset(ax, cands, None, None, np.array([5.0, 0.0, 1.0]), 0.0) is None
    plt.close(fig)


def _rate(k, n):
    return {"count": k, "rate": k / n, "ci95": [max(k / n - 0.3, 0), min(k / n + 0.3, 1)]}


def test_report_png_plots_goal_rate_with_k_of_n_per_variant_and_case():
    import matplotlib.pyplot as plt

    def row(v, c, goals, n=3):
        return {"variant": v, "case": c, "episodes": n, "goal": _rate(goals, n), "collision": _rate(0, n),
                "stop": _rate(n - goals, n), "timeout": _rate(0, n), "error": _rate(0, n)}

    report = {"suite": "mini", "episodes": 12, "variants": ["horizon", "primitives"], "cases": ["straight", "left-turn", "dead-end"],
              "navigable": {"rows": [row("horizon", "all", 5, 6), row("horizon", "straight", 3), row("horizon", "left-turn", 2),
                                     row("primitives", "all", 4, 6), row("primitives", "straight", 3),
                                     row("primitives", "left-turn", 1)]},
              "dead_end": {"rows": [{"variant": "horizon", "case": "dead-end", "episodes": 3, "correct_stop": _rate(3, 3)},
                                    {"variant": "primitives", "case": "dead-end", "episodes": 3, "correct_stop": _rate(2, 3)}]},
              "_progress_by_variant": {"horizon": [0.9, 0.95, 1.0], "primitives": [0.5, 0.9]}}
    fig = bench_report_figure(report)
    titles = [a.get_title() for a in fig.axes]
    assert any(t.startswith("goal rate per case") for t in titles) and any(t.startswith("dead ends") for t in titles)
    goal_ax = next(a for a in fig.axes if a.get_title().startswith("goal rate"))
    labels = sorted(t.get_text() for t in goal_ax.texts)
    assert labels == sorted(["3/3", "2/3", "3/3", "1/3"]), labels
    assert [t.get_text() for t in goal_ax.get_xticklabels()] == ["straight", "left-turn"]
    outcome_ax = next(a for a in fig.axes if a.get_title().startswith("outcomes per variant"))
    assert sorted(t.get_text() for t in outcome_ax.texts) == ["n=6", "n=6"]
    assert _legend_labels(fig) == ["horizon", "primitives"]
    plt.close(fig)
    assert bench_report_figure({"variants": [], "cases": []}) is None


def test_mononav_primitives_draws_the_default_horizon_library(tmp_path, capsys):
    from pathlib import Path

    from mononav_core.cli import main

    default = Path(__file__).resolve().parents[1] / "configs" / "default.yaml"
    out = tmp_path / "horizon.png"
    assert main(["primitives", str(default), "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    said = capsys.readouterr().out
    assert "horizon: 16 segments (14 moving" in said and "2 yaw in place" in said, said


@pytest.mark.parametrize("planner, words", [("rrtstar", "planner.type: is 'rrtstar', which has no motion-primitive library")])
def test_mononav_primitives_on_a_planner_without_a_library_is_one_line(tmp_path, capsys, planner, words):
    from mononav_core.cli import main

    cfg = tmp_path / "run.yaml"
    cfg.write_text(f"planner:\n  type: {planner}\n")
    assert main(["primitives", str(cfg), "--plot", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
