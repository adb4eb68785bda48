"""A benchmark's ``report.png``: rates per case and variant (Wilson 95 %), outcome mix, progress."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional

import numpy as np

__all__ = ["plot_bench_report", "bench_report_figure"]


def _k_of_n(entry: Optional[dict[str, Any]], n: int) -> str:
    return f"{entry['count']}/{n}" if entry and entry.get("count") is not None else ""


def plot_bench_report(report: dict[str, Any], path: str | os.PathLike[str]) -> Optional[Path]:
    """Write ``report.png`` (see :func:`bench_report_figure`); None when there is nothing to plot."""
    import matplotlib.pyplot as plt

    fig = bench_report_figure(report)
    if fig is None:
        return None
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return Path(path)


def bench_report_figure(report: dict[str, Any]) -> Any:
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

    def bars(ax: Any, rows: list[dict[str, Any]], key: str, title: str, cases: list[str]) -> None:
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
