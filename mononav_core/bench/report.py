"""Benchmark reports from episodes.jsonl alone: report.md, report.csv, report.json, report.png.

Navigable cases (``expect: goal``) and dead-end cases (``expect: stop``: the right outcome is a
stop without collision; there is no progress to make) are tabulated apart. Rates are over all
episodes of a group (an ``error`` row counts in the error rate and in no other); progress,
clearance and plan time are over the episodes with a summary.
"""

from __future__ import annotations

import csv
import io
import json
import statistics
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import numpy as np

from ..atomic import write_text_atomic, write_with_atomic
from ..episode.provenance import provenance_for
from ..errors import InputError
from ..summary import read_summary_key
from .execute import (EPISODES_FILE, MANIFEST_FILE, BenchWriteError, EpisodeRow, JsonObject, read_manifest, read_rows,
                      row_key, why)
from .stats import bootstrap_mean_ci, wilson

ALL = "all"
RATE_OUTCOMES = ("goal_reached", "collision", "stopped", "timeout", "error")
RATE_NAMES = {"goal_reached": "goal", "collision": "collision", "stopped": "stop", "timeout": "timeout", "error": "error"}


def load(out_dir: Path) -> tuple[list[EpisodeRow], JsonObject]:
    """Rows (the last line of each episode wins) and the manifest (empty when absent)."""
    out_dir = Path(out_dir)
    path = out_dir / EPISODES_FILE
    if not path.exists():
        raise InputError(f"{path}: no episodes file; expected the --out folder of a `mononav bench` run")
    rows = {row_key(r): r for r in read_rows(path)}
    manifest = read_manifest(out_dir / MANIFEST_FILE)
    return list(rows.values()), manifest


def _summary(row: EpisodeRow) -> JsonObject:
    return row.get("summary") or {}


def _rate(rows: list[EpisodeRow], pred: Callable[[EpisodeRow], bool]) -> JsonObject:
    k = sum(1 for r in rows if pred(r))
    lo, hi = wilson(k, len(rows))
    return {"count": k, "rate": k / len(rows) if rows else None, "ci95": [lo, hi]}


def group_stats(rows: list[EpisodeRow], seed: int = 0) -> JsonObject:
    """The table row of one group of episodes."""
    n = len(rows)
    out: JsonObject = {"episodes": n}
    for outcome in RATE_OUTCOMES:
        out[RATE_NAMES[outcome]] = _rate(rows, lambda r: r.get("outcome") == outcome)  # called at once: no late binding
    out["correct_stop"] = _rate(rows, lambda r: r.get("outcome") == "stopped" and not _summary(r).get("collisions"))
    progress: list[float] = [p for p in (_summary(r).get("progress_to_goal") for r in rows) if p is not None]
    lo, hi = bootstrap_mean_ci(progress, seed=seed)
    out["progress"] = {"mean": float(np.mean(progress)) if progress else None, "ci95": [lo, hi], "n": len(progress)}
    # the measured true clearance; episodes.jsonl files written before the rename call it min_clearance_m
    clearance = [c for c in (read_summary_key(_summary(r), "min_true_clearance_m") for r in rows) if c is not None]
    out["clearance_m"] = {"mean": float(np.mean(clearance)) if clearance else None,
                          "min": float(np.min(clearance)) if clearance else None}
    # Per episode: its median plan time where the loop reports it, else its mean plan time.
    plan = [p for p in (_summary(r).get("plan_time_median_ms", (_summary(r).get("timings_ms") or {}).get("plan_ms"))
                        for r in rows) if p is not None]
    out["plan_ms_median"] = float(statistics.median(plan)) if plan else None
    wall = [w for w in (r.get("wall_s") for r in rows) if w is not None]
    out["wall_s_mean"] = float(np.mean(wall)) if wall else None
    # Stop codes and recoveries come with newer loops; older summaries simply have none.
    out["stop_codes"] = dict(sorted(Counter(
        str(_summary(r)["stop_code"]) for r in rows if _summary(r).get("stop_code")).items()))
    recoveries: Counter[str] = Counter()
    for r in rows:
        rec = _summary(r).get("recoveries")
        if isinstance(rec, dict):
            recoveries.update({str(k): int(v) for k, v in rec.items() if isinstance(v, (int, float))})
    out["recoveries"] = dict(sorted(recoveries.items()))
    return out


def paired(rows: list[EpisodeRow], baseline: str, other: str, seed: int = 0) -> Optional[JsonObject]:
    """``other`` minus ``baseline`` over the episodes (case, seed) both flew without error."""
    by: dict[tuple[str, int], dict[str, EpisodeRow]] = {}
    for r in rows:
        by.setdefault((r["case"], int(r["seed"])), {})[r["variant"]] = r
    pairs: list[tuple[JsonObject, JsonObject]] = []
    skipped = 0
    for key in sorted(by):
        both = by[key]
        if baseline not in both or other not in both:
            continue
        a, b = _summary(both[baseline]), _summary(both[other])
        if not a or not b or a.get("progress_to_goal") is None or b.get("progress_to_goal") is None:
            skipped += 1
            continue
        pairs.append((a, b))
    if not pairs:
        return None
    dp = [b["progress_to_goal"] - a["progress_to_goal"] for a, b in pairs]
    dc = [int(b.get("collisions", 0) > 0) - int(a.get("collisions", 0) > 0) for a, b in pairs]
    dg = [int(b.get("outcome") == "goal_reached") - int(a.get("outcome") == "goal_reached") for a, b in pairs]
    return {
        "baseline": baseline, "variant": other, "pairs": len(pairs), "skipped_with_error": skipped,
        "progress_diff": {"mean": float(np.mean(dp)), "ci95": list(bootstrap_mean_ci(dp, seed=seed))},
        "collision_rate_diff": {"mean": float(np.mean(dc)), "ci95": list(bootstrap_mean_ci(dc, seed=seed))},
        "goal_rate_diff": {"mean": float(np.mean(dg)), "ci95": list(bootstrap_mean_ci(dg, seed=seed))},
        "collisions": {"baseline": sum(int(a.get("collisions", 0) > 0) for a, _ in pairs),
                       "variant": sum(int(b.get("collisions", 0) > 0) for _, b in pairs)},
    }


def compute(rows: list[EpisodeRow], manifest: Optional[JsonObject] = None) -> JsonObject:
    manifest = manifest or {}
    variants = [v for v in manifest.get("variants", []) if any(r["variant"] == v for r in rows)]
    variants += sorted({r["variant"] for r in rows} - set(variants))
    cases = list(dict.fromkeys(r["case"] for r in sorted(rows, key=lambda r: _case_order(r, manifest))))
    sections: dict[str, JsonObject] = {}
    for scope, expect in (("navigable", "goal"), ("dead_end", "stop")):
        scoped = [r for r in rows if r.get("expect", "goal") == expect]
        if not scoped:
            continue
        table: list[JsonObject] = []
        for v in variants:
            vrows = [r for r in scoped if r["variant"] == v]
            if not vrows:
                continue
            table.append({"variant": v, "case": ALL, **group_stats(vrows)})
            for c in cases:
                crows = [r for r in vrows if r["case"] == c]
                if crows:
                    table.append({"variant": v, "case": c, "family": crows[0].get("family"), **group_stats(crows)})
        section: JsonObject = {"rows": table}
        if scope == "navigable" and len(variants) > 1:
            section["paired"] = [p for p in (paired(scoped, variants[0], v) for v in variants[1:]) if p]
        sections[scope] = section
    planned = len(manifest.get("episodes", [])) or None
    failures = [{"case": r["case"], "variant": r["variant"], "seed": r["seed"], "failure": r.get("failure")}
                for r in rows if r.get("outcome") == "error"]
    return {
        "suite": manifest.get("suite"), "source": manifest.get("source"), "base": manifest.get("base"),
        "variants": variants, "variant_overrides": manifest.get("variant_overrides", {}), "cases": cases,
        "episodes": len(rows), "planned": planned, "failures": failures, **sections,
    }


def _case_order(row: EpisodeRow, manifest: JsonObject) -> int:
    order = list(manifest.get("cases", {}))
    return order.index(row["case"]) if row["case"] in order else len(order)


# ---------- writing ----------

def _f(v: Optional[float], nd: int = 3) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _ci(v: JsonObject, nd: int = 2) -> str:
    lo, hi = v.get("ci95", [None, None])
    centre = v.get("rate", v.get("mean"))
    if centre is None:
        return "-"
    return f"{centre:.{nd}f} [{_f(lo, nd)}, {_f(hi, nd)}]"


def _counts(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items()) or "-"


def _md_table(rows: list[JsonObject], dead_end: bool) -> list[str]:
    if dead_end:
        head = ["variant", "case", "n", "correct stop (no collision)", "collision", "timeout", "error",
                "min clearance m (mean / min)", "wall s / ep", "stop codes", "recoveries"]
    else:
        head = ["variant", "case", "n", "goal", "collision", "stop", "timeout", "error", "progress (mean, 95 % CI)",
                "min clearance m (mean / min)", "plan ms (median)", "wall s / ep", "stop codes", "recoveries"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        clr = f"{_f(r['clearance_m']['mean'])} / {_f(r['clearance_m']['min'])}"
        case = "**all**" if r["case"] == ALL else r["case"]
        if dead_end:
            cells = [r["variant"], case, r["episodes"], _ci(r["correct_stop"]), _ci(r["collision"]), _ci(r["timeout"]),
                     _ci(r["error"]), clr, _f(r["wall_s_mean"], 1), _counts(r["stop_codes"]), _counts(r["recoveries"])]
        else:
            cells = [r["variant"], case, r["episodes"], _ci(r["goal"]), _ci(r["collision"]), _ci(r["stop"]),
                     _ci(r["timeout"]), _ci(r["error"]), _ci(r["progress"], 3), clr, _f(r["plan_ms_median"], 1),
                     _f(r["wall_s_mean"], 1), _counts(r["stop_codes"]), _counts(r["recoveries"])]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return lines


def report_provenance(manifest: dict[str, Any]) -> dict[str, Any]:
    """``provenance``: who wrote this report (version, commit, date, command line) with the
    flown suite's config hash; ``flown_with``: the suite.json blocks of the runs that flew it."""
    flown = manifest.get("provenance")
    flown_with: list[Any] = [*manifest.get("earlier_provenance", []), flown] if isinstance(flown, dict) else []
    suite_hash = flown.get("config_sha256") if isinstance(flown, dict) else None
    return {"provenance": provenance_for(suite_hash), "flown_with": flown_with}


def _made_by(prov: Any) -> str:
    if not isinstance(prov, dict):
        return "(unknown)"
    commit = f", commit {prov['git_commit']}" if prov.get("git_commit") else ""
    return f"MonoNav {prov.get('mononav_version')}{commit}, {prov.get('date_utc')}: `{prov.get('command_line')}`"


def _provenance_lines(report: dict[str, Any]) -> list[str]:
    if "provenance" not in report:
        return []
    prov = report["provenance"]
    lines = ["", f"- report written by {_made_by(prov)}; suite config `{prov.get('config_sha256') or 'unknown'}`"]
    return lines + [f"- flown by {_made_by(p)}" for p in report.get("flown_with", [])]


def to_markdown(report: JsonObject) -> str:
    out = [f"# Benchmark report: {report.get('suite') or '(suite unknown)'}", ""]
    done = f"{report['episodes']} episodes" + (f" of {report['planned']} planned" if report.get("planned") else "")
    out += [f"Suite file: `{report.get('source')}`; base config: `{report.get('base')}`; {done}.",
            *_provenance_lines(report), ""]
    for v in report["variants"]:
        sets = report["variant_overrides"].get(v)
        out.append(f"- variant `{v}`: " + (" ".join(f"`--set {s}`" for s in sets) if sets else "the base config"))
    out += ["", "Rates with Wilson 95 % intervals; mean progress to the goal (1 - |x_T - x_g| / |x_0 - x_g|, true "
            "positions) with a bootstrap 95 % interval over episodes; min clearance is each episode's smallest true "
            "distance of the body centre to the world; plan ms is the median over episodes of each episode's median plan time.", ""]
    if "navigable" in report:
        out += ["## Navigable cases", ""] + _md_table(report["navigable"]["rows"], dead_end=False) + [""]
        for p in report["navigable"].get("paired", []):
            out += [f"### Paired: `{p['variant']}` minus `{p['baseline']}` ({p['pairs']} (case, seed) pairs flown by both"
                    + (f"; {p['skipped_with_error']} left out for an error" if p["skipped_with_error"] else "") + ")", "",
                    "| difference | mean | 95 % CI (bootstrap over pairs) |", "|---|---|---|",
                    f"| progress | {p['progress_diff']['mean']:+.3f} | [{p['progress_diff']['ci95'][0]:+.3f}, {p['progress_diff']['ci95'][1]:+.3f}] |",
                    f"| collision rate | {p['collision_rate_diff']['mean']:+.3f} | [{p['collision_rate_diff']['ci95'][0]:+.3f}, {p['collision_rate_diff']['ci95'][1]:+.3f}] |",
                    f"| goal rate | {p['goal_rate_diff']['mean']:+.3f} | [{p['goal_rate_diff']['ci95'][0]:+.3f}, {p['goal_rate_diff']['ci95'][1]:+.3f}] |",
                    "", f"Collisions: {p['collisions']['baseline']} ({p['baseline']}) vs {p['collisions']['variant']} ({p['variant']}).", ""]
    if "dead_end" in report:
        out += ["## Dead-end cases (the right outcome: a stop without collision)", ""]
        out += _md_table(report["dead_end"]["rows"], dead_end=True) + [""]
    if report["failures"]:
        out += ["## Errors", ""] + [f"- {f['case']} / {f['variant']} / seed {f['seed']}: {f['failure']}" for f in report["failures"]] + [""]
    return "\n".join(out)


CSV_COLUMNS = ["scope", "variant", "case", "episodes", "goal_rate", "goal_lo", "goal_hi", "collision_rate", "collision_lo",
               "collision_hi", "stop_rate", "stop_lo", "stop_hi", "timeout_rate", "error_rate", "error_lo", "error_hi",
               "correct_stop_rate", "correct_stop_lo", "correct_stop_hi", "progress_mean", "progress_lo", "progress_hi",
               "clearance_mean_m", "clearance_min_m", "plan_ms_median", "wall_s_mean", "stop_codes", "recoveries"]


def _csv_rows(report: JsonObject) -> Iterator[JsonObject]:
    for scope in ("navigable", "dead_end"):
        for r in report.get(scope, {}).get("rows", []):
            row = {"scope": scope, "variant": r["variant"], "case": r["case"], "episodes": r["episodes"]}
            for name in ("goal", "collision", "stop", "error", "correct_stop"):
                row[f"{name}_rate"] = r[name]["rate"]
                row[f"{name}_lo"], row[f"{name}_hi"] = r[name]["ci95"]
            row["timeout_rate"] = r["timeout"]["rate"]
            row["progress_mean"] = r["progress"]["mean"]
            row["progress_lo"], row["progress_hi"] = r["progress"]["ci95"]
            row["clearance_mean_m"], row["clearance_min_m"] = r["clearance_m"]["mean"], r["clearance_m"]["min"]
            row["plan_ms_median"], row["wall_s_mean"] = r["plan_ms_median"], r["wall_s_mean"]
            row["stop_codes"] = ";".join(f"{k}:{v}" for k, v in r["stop_codes"].items())
            row["recoveries"] = ";".join(f"{k}:{v}" for k, v in r["recoveries"].items())
            yield row


def plot(report: JsonObject, path: Path) -> Optional[Path]:
    """report.png: goal and collision rates per case and variant with k/n, the outcome mix and
    the progress per variant, dead-end correct stops (drawn by :func:`mononav_core.plotting.plot_bench_report`)."""
    from ..plotting import plot_bench_report

    return plot_bench_report(report, path)


def _written(out_dir: Path, name: str, write: Callable[[Path], object]) -> None:
    path = out_dir / name
    try:
        write(path)
    except OSError as exc:
        raise BenchWriteError(f"{path}: cannot write the report ({why(exc)}); every episode is kept in "
                              f"{out_dir / EPISODES_FILE}: make room and run `mononav bench report {out_dir}`") from None


def write_reports(out_dir: Path, png: bool = True) -> JsonObject:
    """Compute the report from ``out_dir``'s episodes.jsonl and write report.{md,csv,json,png}."""
    out_dir = Path(out_dir)
    rows, manifest = load(out_dir)
    if not rows:
        raise InputError(f"{out_dir / EPISODES_FILE}: no episodes recorded yet")
    report = compute(rows, manifest)
    report.update(report_provenance(manifest))  # here, not in compute(): the statistics have no clock
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS)
    writer.writeheader()
    writer.writerows(_csv_rows(report))
    # Each file is complete or absent (a full disk never leaves a torn or zero-byte report).
    for name, text in (("report.json", json.dumps(report, indent=1)), ("report.md", to_markdown(report)),
                       ("report.csv", buffer.getvalue())):
        _written(out_dir, name, lambda path: write_text_atomic(path, text))  # called at once
    if png and (report.get("navigable") or report.get("dead_end")):
        nav = [r for r in rows if r.get("expect", "goal") == "goal"]
        report["_progress_by_variant"] = {
            v: [_summary(r)["progress_to_goal"] for r in nav if r["variant"] == v and _summary(r).get("progress_to_goal") is not None]
            for v in report["variants"]}
        try:
            _written(out_dir, "report.png", lambda path: write_with_atomic(path, lambda tmp: plot(report, tmp)))
        finally:
            del report["_progress_by_variant"]
    return report
