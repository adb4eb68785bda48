"""The paper's depth metrics on held-out simulator worlds, per family, near (< 2 m) and far.

    python bench/eval_depth_heldout.py configs/sim-compact.yaml [--seeds 1000-1002] [--frames 30]
        [--appearance both|standard|randomized] [--set KEY=VALUE ...] [--json OUT.json]

For every world family x seed x appearance it runs ``mononav eval-depth CONFIG --json`` (the
views a run sees, flown by the config's planner) on the standard suite's case for that family
(two seeded random obstacles), then prints the mean over seeds of delta1, REL and RMSE, overall
and for ground truth nearer / farther than 2 m, beside the MonoNav paper's ZoeDepth figures on
its hallway. World seeds from 1000 up are never used for training data (record-training-data
refuses them), so these worlds are unseen by any model trained here.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

FAMILIES = ("straight-hallway", "t-intersection", "left-turn", "right-turn", "curved-hallway",
            "open-hall-columns", "dead-end")
PAPER = {"delta1": 0.62, "rel": 0.48, "rmse_m": 1.05}


def seeds_of(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def one(config: str, family: str, seed: int, randomized: bool, frames: int, extra: list[str]) -> dict:
    sets = [f"seed={seed}", f"vehicle.world.family={family}", "vehicle.world.obstacles=[]",
            f"vehicle.world.random_obstacles={0 if family == 'dead-end' else 2}"]
    if randomized:
        sets.append("vehicle.world.appearance={randomize: true}")
    cmd = [sys.executable, "-m", "mononav_core", "eval-depth", config, "--frames", str(frames), "--json"]
    for s in sets + extra:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}\n{proc.stderr.strip()}")
    return json.loads(proc.stdout)


def mean(values) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--seeds", default="1000-1002")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--appearance", choices=["both", "standard", "randomized"], default="both")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--json", default=None, help="also write every report to this file")
    args = ap.parse_args()
    seeds = seeds_of(args.seeds)
    if any(s < 1000 for s in seeds):
        raise SystemExit("--seeds: held-out worlds are seeds 1000 and up (0-999 are training seeds)")
    looks = {"both": [False, True], "standard": [False], "randomized": [True]}[args.appearance]
    rows, reports = [], []
    for randomized in looks:
        for family in args.families.split(","):
            got = [one(args.config, family, s, randomized, args.frames, args.overrides) for s in seeds]
            reports += [{"family": family, "seed": s, "randomized": randomized, **r} for s, r in zip(seeds, got)]
            row = {"appearance": "randomized" if randomized else "standard", "family": family}
            for part, key in (("", "metrics"), ("near_", "metrics_near"), ("far_", "metrics_far")):
                for m in ("delta1", "rel", "rmse_m"):
                    row[part + m] = mean(r[key][m] for r in got)
            rows.append(row)
            print(f"{row['appearance']:10s} {family:18s} delta1 {row['delta1']:.3f} REL {row['rel']:.3f} "
                  f"RMSE {row['rmse_m']:.2f} m | <2 m: delta1 {row['near_delta1']:.3f} REL {row['near_rel']:.3f} | "
                  f">=2 m: delta1 {row['far_delta1']:.3f} REL {row['far_rel']:.3f}", flush=True)
    print(f"\nmean over {len(rows)} (appearance, family) cells, seeds {args.seeds}, {args.frames} frames each; "
          f"paper ZoeDepth on its hallway: delta1 {PAPER['delta1']}, REL {PAPER['rel']}, RMSE {PAPER['rmse_m']} m")
    for look in sorted({r["appearance"] for r in rows}):
        sel = [r for r in rows if r["appearance"] == look]
        print(f"{look:10s} all families       delta1 {mean(r['delta1'] for r in sel):.3f} REL {mean(r['rel'] for r in sel):.3f} "
              f"RMSE {mean(r['rmse_m'] for r in sel):.2f} m | <2 m REL {mean(r['near_rel'] for r in sel):.3f} | "
              f">=2 m REL {mean(r['far_rel'] for r in sel):.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "reports": reports}, indent=1, default=str))


if __name__ == "__main__":
    main()
