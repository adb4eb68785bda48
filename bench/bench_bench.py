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

Measured 2026-12-20 on the 2-core development machine with nothing else running (load 0.6 at
the start, 2.9 at the end), `--episodes 8 --max-time-s 15`: in process 39.5 s (4.93 s/episode,
12.17 episodes/min); Ray 1 worker 40.1 s (11.98/min) including 4.3 s of Ray start-up and
shut-down; Ray 2 workers 26.6 s (18.05/min): **1.51x of 1 worker (1.60x with start-up removed)**;
Ray's overhead **-0.46 s/episode = -9.4 %** of an episode (goal <= 5 %: met; negative because a
Ray worker runs with OMP_NUM_THREADS=1, which spares the thread oversubscription of an
in-process episode); identical summaries in all three. Two workers cannot reach 2x here: one
episode alone already keeps ~2.2 cores busy (`plan_time_split.py`: 4.3 simulated s per wall s,
1.95 per CPU s), so the second worker mostly fills the gaps. With the default 4 s episodes the
ratio reads 1.11x (1.20x steady): start-up dominates. (2026-12-15, at load ~20, the figures were
swamped by other jobs: 0.87x.)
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
