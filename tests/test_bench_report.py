"""Benchmark reports from an episodes.jsonl alone: intervals, groups, paired comparison, files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from mononav_core.bench.report import compute, write_reports
from mononav_core.bench.stats import bootstrap_mean_ci, wilson
from mononav_core.cli import main
from mononav_core.errors import InputError


def test_wilson_matches_published_values():
    # Brown, Cai & DasGupta (2001) / any table: 0 of 10 -> [0, 0.278]; 5 of 10 -> [0.237, 0.763].
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson(10, 10)[1] == 1.0 and wilson(10, 10)[0] == pytest.approx(0.7225, abs=1e-4)
    assert wilson(0, 0) == (None, None)


def test_bootstrap_interval_is_seeded_contains_the_mean_and_narrows_with_episodes():
    rng = np.random.default_rng(3)
    small, large = rng.uniform(0, 1, 10), rng.uniform(0, 1, 400)
    lo, hi = bootstrap_mean_ci(small)
    assert lo < small.mean() < hi
    assert bootstrap_mean_ci(small) == (lo, hi)  # same data, same interval
    lo2, hi2 = bootstrap_mean_ci(large)
    assert hi2 - lo2 < (hi - lo) / 3
    # Normal-theory check on many episodes: half-width ~ 1.96 sd / sqrt(n).
    assert (hi2 - lo2) / 2 == pytest.approx(1.96 * large.std() / np.sqrt(large.size), rel=0.15)
    assert bootstrap_mean_ci([0.4]) == (0.4, 0.4) and bootstrap_mean_ci([]) == (None, None)


def row(case, variant, seed, outcome, progress=None, collisions=0, expect="goal", clearance=0.3, stop_code=None,
        recoveries=None, failure=None):
    summary = None
    if outcome != "error" or failure is None:
        summary = {"outcome": outcome, "progress_to_goal": progress, "collisions": collisions, "min_true_clearance_m": clearance,
                   "timings_ms": {"plan_ms": 20.0}, "plan_time_median_ms": 18.0 + seed, "wall_time_s": 3.0}
        if stop_code:
            summary["stop_code"] = stop_code
        if recoveries is not None:
            summary["recoveries"] = recoveries
    return {"case": case, "family": case, "expect": expect, "variant": variant, "seed": seed, "overrides": [],
            "outcome": outcome, "summary": summary, "failure": failure, "wall_s": 4.0, "node": None}


def synthetic_rows():
    rows = []
    for seed in range(10):
        # Baseline: goals in half the seeds, stops otherwise; "risky": more progress, 3 collisions.
        base_goal = seed % 2 == 0
        rows.append(row("hall", "base", seed, "goal_reached" if base_goal else "stopped", 0.95 if base_goal else 0.5,
                        stop_code=None if base_goal else "no_valid_path"))
        crash = seed < 3
        rows.append(row("hall", "risky", seed, "collision" if crash else "goal_reached", 0.7 if crash else 0.97,
                        collisions=int(crash), clearance=0.0 if crash else 0.2,
                        recoveries={"yaw-scan": 1} if seed == 5 else {}))
    rows.append(row("hall", "risky", 10, "error", failure="depth plugin 'x' failed on frame 3: boom"))
    rows.append(row("dead", "base", 0, "stopped", 0.1, expect="stop", stop_code="no_valid_path"))
    rows.append(row("dead", "base", 1, "collision", 0.2, collisions=1, expect="stop"))
    return rows


def test_groups_rates_intervals_and_fallbacks():
    report = compute(synthetic_rows(), {"variants": ["base", "risky"], "suite": "syn"})
    nav = {(r["variant"], r["case"]): r for r in report["navigable"]["rows"]}
    base, risky = nav[("base", "all")], nav[("risky", "all")]
    assert base["episodes"] == 10 and base["goal"]["rate"] == 0.5 and base["stop"]["rate"] == 0.5
    assert base["goal"]["ci95"] == pytest.approx(list(wilson(5, 10)))
    assert base["progress"]["mean"] == pytest.approx(0.725)
    assert base["progress"]["ci95"][0] < 0.725 < base["progress"]["ci95"][1]
    assert base["stop_codes"] == {"no_valid_path": 5}
    # 11 episodes, one error: counted in the error rate, not in progress.
    assert risky["episodes"] == 11 and risky["error"]["count"] == 1 and risky["progress"]["n"] == 10
    assert risky["collision"]["rate"] == pytest.approx(3 / 11)
    assert risky["clearance_m"]["min"] == 0.0 and risky["recoveries"] == {"yaw-scan": 1}
    assert risky["stop_codes"] == {}  # summaries without stop_code: counted as none, no failure
    assert base["plan_ms_median"] == pytest.approx(22.5)  # median of 18..27
    dead = {(r["variant"], r["case"]): r for r in report["dead_end"]["rows"]}[("base", "all")]
    assert dead["correct_stop"]["count"] == 1 and dead["collision"]["count"] == 1
    assert report["failures"] == [{"case": "hall", "variant": "risky", "seed": 10, "failure": "depth plugin 'x' failed on frame 3: boom"}]


def test_paired_comparison_uses_episodes_both_variants_flew():
    report = compute(synthetic_rows(), {"variants": ["base", "risky"]})
    (p,) = report["navigable"]["paired"]
    assert p["baseline"] == "base" and p["variant"] == "risky" and p["pairs"] == 10
    diffs = [(0.7 if s < 3 else 0.97) - (0.95 if s % 2 == 0 else 0.5) for s in range(10)]
    assert p["progress_diff"]["mean"] == pytest.approx(np.mean(diffs))
    assert p["collision_rate_diff"]["mean"] == pytest.approx(0.3)
    lo, hi = p["collision_rate_diff"]["ci95"]
    assert 0 <= lo < 0.3 < hi
    assert p["collisions"] == {"baseline": 0, "variant": 3}


def test_report_files_and_the_report_command(tmp_path, capsys):
    with open(tmp_path / "episodes.jsonl", "w") as f:
        for r in synthetic_rows():
            f.write(json.dumps(r) + "\n")
        f.write('{"case": "hall", "vari')  # a torn last line (killed mid-write) is ignored
    assert main(["bench", "report", str(tmp_path)]) == 0
    assert "navigable  base" in capsys.readouterr().out
    md = (tmp_path / "report.md").read_text()
    assert "## Navigable cases" in md and "## Dead-end cases" in md and "Paired: `risky` minus `base`" in md
    assert "0.50 [0.24, 0.76]" in md  # base goal rate with its Wilson interval
    with open(tmp_path / "report.csv") as f:
        table = list(csv.DictReader(f))
    assert {(r["scope"], r["variant"], r["case"]) for r in table} >= {("navigable", "base", "all"), ("dead_end", "base", "dead")}
    assert json.loads((tmp_path / "report.json").read_text())["episodes"] == len(synthetic_rows())
    assert (tmp_path / "report.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_of_a_folder_without_episodes_is_one_line(tmp_path, capsys):
    with pytest.raises(InputError, match=r"episodes.jsonl: no episodes file"):
        write_reports(tmp_path)
    assert main(["bench", "report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no episodes file" in err


@pytest.mark.parametrize("argv, message", [
    (["bench", "report"], "bench report: expected the results folder"),
    (["bench", "no-such-suite.yaml"], "no-such-suite.yaml: cannot read config"),
    (["bench", "benchmarks/smoke.yaml", "--workers", "-1"], "--workers -1: expected 0 (in this process) or a positive number"),
    (["bench", "benchmarks/smoke.yaml", "--variant", "fast:planner"], "--variant fast: 'planner': expected KEY=VALUE"),
])
def test_command_mistakes_are_one_line(argv, message, capsys, monkeypatch):
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
