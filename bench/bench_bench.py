"""How fast `mononav bench` flies episodes: 1 vs 2 local Ray workers, and Ray's cost per episode.

    python bench/bench_bench.py [--episodes 4] [--max-time-s 4]

Flies the same short episodes (straight hallway, 2 random obstacles, seeds 0..N-1, the default
config) three ways, all measured in this process:

1. in process, one after the other (the runner called directly, after one warm-up episode);
2. `run_suite` on a local Ray instance with 1 worker;
3. the same with 2 workers.

It prints episodes per minute for each, the 2-vs-1-worker ratio, Ray's start-up + shut-down time,
and Ray's per-episode overhead: (Ray 1-worker time - start-up - in-process time) / episodes, as a
share of an episode's in-process wall time (goal <= 5 %). It also checks that the three ways gave
the same summaries (timing fields aside).

Measured 2026-12-15 on the 2-core development machine with six engineers' jobs running (load
average about 20, so every figure is dominated by the load, not by Ray): in process 43.8 s
(10.95 s/episode, 5.48 episodes/min); Ray 1 worker 45.9 s (5.23/min) including 17.7 s of Ray
start-up and shut-down; Ray 2 workers 52.6 s (4.57/min, 0.87x of 1 worker: two workers cannot
help on a saturated machine); overhead estimate -3.9 s/episode (negative: the load varied more
between the phases than Ray costs); identical summaries in all three. Re-measure on a quiet
machine for the ratios; the 2-vs-1 ratio is expected near 2 there and Ray's per-task cost
(serialising a ~3 kB task and its summary) is milliseconds against seconds of flight.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--max-time-s", type=float, default=4.0, help="simulated seconds per episode")
    args = ap.parse_args()

    import ray

    from mononav_core.bench import execute
    from mononav_core.bench.suite import load_suite

    tmp = Path(tempfile.mkdtemp(prefix="bench-bench-"))
    path = tmp / "suite.yaml"
    path.write_text(yaml.safe_dump({
        "base": str(REPO / "configs" / "default.yaml"), "seeds": args.episodes,
        "set": [f"run.max_time_s={args.max_time_s}"],
        "cases": [{"family": "straight-hallway", "world": {"random_obstacles": 2, "obstacles": []}}],
    }))
    suite = load_suite(path)
    n = len(suite.episodes)

    warm = execute.episode_task(suite.episodes[0], suite, None)
    execute.run_episode(warm)  # imports and caches, as a long-lived worker has them
    t0 = time.perf_counter()
    inproc = [execute.run_episode(execute.episode_task(e, suite, None)) for e in suite.episodes]
    t_inproc = time.perf_counter() - t0
    per_episode = t_inproc / n

    t0 = time.perf_counter()
    execute._ray_init(1, None)
    ray.shutdown()
    t_startup = time.perf_counter() - t0

    results = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        rows, _ = execute.run_suite(suite, tmp / f"w{workers}", workers=workers, progress=False)
        results[workers] = (time.perf_counter() - t0, rows)

    def key(rows):
        return {(r["case"], r["seed"]): execute.comparable(r["summary"]) for r in rows}

    same = key(inproc) == key(results[1][1]) == key(results[2][1])
    errors = sum(r["outcome"] == "error" for rs in (inproc, results[1][1], results[2][1]) for r in rs)
    t1, t2 = results[1][0], results[2][0]
    overhead = (t1 - t_startup - t_inproc) / n
    print(f"{n} episodes of {args.max_time_s:g} simulated s; {execute.os.cpu_count()} cores")
    print(f"in process          {t_inproc:7.1f} s  {60 * n / t_inproc:6.2f} episodes/min  ({per_episode:.2f} s/episode)")
    print(f"ray, 1 worker       {t1:7.1f} s  {60 * n / t1:6.2f} episodes/min  (start-up + shut-down {t_startup:.1f} s)")
    print(f"ray, 2 workers      {t2:7.1f} s  {60 * n / t2:6.2f} episodes/min")
    print(f"2 vs 1 worker       {t1 / t2:.2f}x  (steady state, start-up removed: {(t1 - t_startup) / max(t2 - t_startup, 1e-9):.2f}x)")
    print(f"ray overhead        {overhead:+.2f} s/episode = {100 * overhead / per_episode:+.1f} % of an episode (goal <= 5 %)")
    print(f"same summaries      {same} (timing fields aside); error rows: {errors}")
    return 0 if same and not errors else 1


if __name__ == "__main__":
    sys.exit(main())
