"""The collision monitor's figures from `mononav bench` results: per variant, the outcomes with
Wilson 95 % intervals, flight time, and what the monitor did (slowed setpoints, stops, crawl
stops); then, for two variants, the paired differences over the (case, seed) pairs both flew.

    python bench/bench_monitor_summary.py runs/bench-a/episodes.jsonl runs/bench-b/episodes.jsonl \
        [--pair VARIANT_A VARIANT_B]

The jsonl files are read as they are (several files: their episodes together, e.g. one variant
flown per file). The paired interval is a bootstrap over pairs (seeded, 10000 draws), as
`mononav bench report` computes its own.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict

import numpy as np


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for k successes in n (Wilson 1927)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]" if n else "-"


def success(e: dict) -> bool:
    """The goal reached; in a case that expects a stop (the dead end), a stop without collision."""
    return e["outcome"] == ("stopped" if e.get("expect") == "stop" else "goal_reached")


def load(paths) -> list[dict]:
    rows = []
    for path in paths:
        with open(path) as f:
            rows += [json.loads(line) for line in f if line.strip()]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("jsonl", nargs="+")
    ap.add_argument("--pair", nargs=2, metavar=("A", "B"), help="paired differences B minus A")
    args = ap.parse_args(argv)
    try:
        rows = load(args.jsonl)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"bench_monitor_summary: cannot read the results: {exc}", file=sys.stderr)
        return 2
    by_variant = defaultdict(list)
    for r in rows:
        by_variant[r["variant"]].append(r)
    print("| variant | n | success (goal; dead end: stop) | collision | stop | timeout | flight s (mean) | slowed setpoints | monitor stops | crawl stops |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for variant, eps in by_variant.items():
        n = len(eps)
        count = lambda o: sum(1 for e in eps if e["outcome"] == o)  # noqa: E731
        summaries = [e.get("summary") or {} for e in eps]
        monitors = [s.get("collision_monitor") or {} for s in summaries]
        flight = [s.get("flight_time_s") for s in summaries if s.get("flight_time_s") is not None]
        slowed = sum(m.get("slowdowns") or 0 for m in monitors)
        stops = sum(m.get("stops") or 0 for m in monitors)
        crawl = sum((m.get("by_source") or {}).get("crawl", 0) for m in monitors)
        on = any(m.get("enabled") for m in monitors)
        print(f"| {variant} | {n} | {rate(sum(success(e) for e in eps), n)} | "
              f"{rate(count('collision'), n)} | {rate(count('stopped'), n)} | {rate(count('timeout'), n)} | "
              f"{np.mean(flight):.1f} | {slowed if on else '-'} | {stops if on else '-'} | {crawl if on else '-'} |")
    if args.pair:
        a, b = args.pair
        key = lambda e: (e["case"], e["seed"])  # noqa: E731
        A = {key(e): e for e in by_variant.get(a, [])}
        B = {key(e): e for e in by_variant.get(b, [])}
        common = sorted(set(A) & set(B))
        if not common:
            print(f"no (case, seed) pair flown by both {a!r} and {b!r}", file=sys.stderr)
            return 2
        rng = np.random.default_rng(0)
        print(f"\nPaired, {b} minus {a}: {len(common)} (case, seed) pairs")
        print("| difference | mean | 95 % CI (bootstrap over pairs) |\n|---|---|---|")
        for name, f in (("success rate", lambda e: float(success(e))),
                        ("collision rate", lambda e: float(e["outcome"] == "collision")),
                        ("progress", lambda e: float((e.get("summary") or {}).get("progress_to_goal") or 0.0)),
                        ("flight s", lambda e: float((e.get("summary") or {}).get("flight_time_s") or 0.0))):
            d = np.array([f(B[k]) - f(A[k]) for k in common])
            boot = d[rng.integers(0, len(d), (10000, len(d)))].mean(axis=1)
            print(f"| {name} | {d.mean():+.3f} | [{np.quantile(boot, 0.025):+.3f}, {np.quantile(boot, 0.975):+.3f}] |")
        changed = [(k, A[k]["outcome"], B[k]["outcome"]) for k in common if A[k]["outcome"] != B[k]["outcome"]]
        for k, oa, ob in changed:
            print(f"- {k[0]} seed {k[1]}: {a} {oa}, {b} {ob}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
