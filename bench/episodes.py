"""Fly a config over several seeds and variants and print the paper's navigation figures.

    python bench/episodes.py configs/default.yaml --seeds 0 1 2 3 \
        --variant oracle-tsdf: \
        --variant "c=0.2:planner.preset=paper-comparison" \
        --variant "occupancy-unknown-occupied:map={type: occupancy, unknown: occupied}"

A variant is ``NAME:KEY=VALUE;KEY=VALUE`` (``--set`` overrides separated by ';'). For each
variant it prints the share of episodes that reached the goal, the collision rate, the mean
progress to the goal (the paper's 1 - |x_T - x_g| / |x_0 - x_g|), the mean minimum true
clearance and the mean wall time per episode. Nothing is written to disk.
"""

from __future__ import annotations

import argparse
import statistics
import time

from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run


def parse_variant(text: str) -> tuple[str, list[str]]:
    name, _, rest = text.partition(":")
    return name or "base", [s.strip() for s in rest.split(";") if s.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("config")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--variant", action="append", default=[], help="NAME:KEY=VALUE;KEY=VALUE")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="override for every variant")
    args = ap.parse_args()
    variants = [parse_variant(v) for v in (args.variant or ["base:"])]
    registry = PluginRegistry()
    print(f"{'variant':<32} {'n':>3} {'goal':>6} {'collide':>8} {'stop':>5} {'progress':>9} {'min clr m':>10} {'wall s':>7}")
    for name, sets in variants:
        rows = []
        for seed in args.seeds:
            config = load_config(args.config, registry, [*args.overrides, *sets, f"seed={seed}"])
            t0 = time.perf_counter()
            summary, _ = execute_run(config, registry, None)
            rows.append((summary, time.perf_counter() - t0))
        n = len(rows)
        outcomes = [s["outcome"] for s, _ in rows]
        progress = [s["progress_to_goal"] for s, _ in rows if s["progress_to_goal"] is not None]
        clearance = [s["min_clearance_m"] for s, _ in rows if s["min_clearance_m"] is not None]
        errors = [s["error"] for s, _ in rows if s["outcome"] == "error"]
        print(f"{name:<32} {n:>3} {outcomes.count('goal_reached') / n:>6.2f} {outcomes.count('collision') / n:>8.2f} "
              f"{outcomes.count('stopped') / n:>5.2f} {statistics.mean(progress) if progress else float('nan'):>9.3f} "
              f"{statistics.mean(clearance) if clearance else float('nan'):>10.3f} "
              f"{statistics.mean(w for _, w in rows):>7.1f}")
        for e in errors:
            print(f"    error: {e}")


if __name__ == "__main__":
    main()
