"""What the Rerun viewer costs a run: wall time with no viewer, and with ``viewer: rerun`` in
``save`` mode (flight.rrd written), measured in this process.

    python bench/bench_viewer.py [--repeats 2] [--max-time-s 5]

Flies the default config (configs/default.yaml, seed 0, ``run.max_time_s`` shortened) in three
variants, interleaved ``repeats`` times after one warm-up episode:

1. ``none``: no viewer section (mononav-rerun installed; its viewer is never imported);
2. ``disabled``: the same with the mononav-rerun distribution switched off (the "unchanged"
   check: 1 and 2 must match within noise);
3. ``save``: ``viewer: {type: rerun, mode: save}``.

It prints the median wall time of each (the runner's own ``wall_time_s``) and the median CPU
time of this process over the run (all threads, Rerun's own included), their ratios save/none
and none/disabled, the time the loop spent inside the viewer's hooks (timed around each hook:
the steadiest figure on a loaded machine) plus the one-time ``import rerun``, as a share of the
no-viewer run (goal <= 15 %), flight.rrd's size, and checks that the three variants flew the
same episode (same frames, replans, final position): the viewer changes nothing it watches.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def fly(variant: str, out: Path, max_time_s: float) -> dict:
    from mononav_core.config import load_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    registry = PluginRegistry(disabled={"mononav-rerun"} if variant == "disabled" else ())
    overrides = [f"run.max_time_s={max_time_s}", "output.progress=off"]
    if variant == "save":
        overrides.append("viewer={type: rerun, mode: save}")
    config = load_config(REPO / "configs" / "default.yaml", registry, overrides)
    cpu0 = time.process_time()  # every thread of this process: Rerun's encoder and writer threads too
    summary, _ = execute_run(config, registry, out)
    cpu_s = time.process_time() - cpu0
    rrd = out / "flight.rrd"
    return {"wall_s": summary["wall_time_s"], "cpu_s": cpu_s, "frames": summary["frames"], "replans": summary["replans"],
            "final": summary["final_world_m"], "rrd_bytes": rrd.stat().st_size if rrd.exists() else 0}


HOOK_S = {"total": 0.0}


def time_viewer_hooks() -> None:
    """Accumulate the time the loop spends inside the viewer's hooks (what a run waits for;
    Rerun's own encoder and writer threads are in the CPU figure)."""
    import functools

    from mononav_rerun.viewer import RerunViewer

    for name in ("mononav_run_start", "mononav_frame_processed", "mononav_plan_computed", "mononav_step",
                 "mononav_run_end", "close"):
        original = getattr(RerunViewer, name)

        @functools.wraps(original)  # keeps pluggy's hookimpl marker and the argument names
        def timed(self, *args, _original=original, **kwargs):
            t0 = time.perf_counter()
            try:
                return _original(self, *args, **kwargs)
            finally:
                HOOK_S["total"] += time.perf_counter() - t0

        setattr(RerunViewer, name, timed)


def import_rerun_s() -> float:
    """The one-time cost of ``import rerun`` in a fresh interpreter (paid by the first viewer of a process)."""
    import subprocess

    code = "import time; t = time.perf_counter(); import rerun; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--max-time-s", type=float, default=5.0, help="simulated seconds per episode")
    args = ap.parse_args()
    os.environ.setdefault("CI", "1")  # Rerun's switch for its analytics (see docs/viewer.md)
    variants = ("none", "disabled", "save")
    results: dict[str, list] = {v: [] for v in variants}
    time_viewer_hooks()
    with tempfile.TemporaryDirectory() as tmp:
        fly("save", Path(tmp) / "warm-up", args.max_time_s)
        for r in range(args.repeats):
            for v in variants:
                before = HOOK_S["total"]
                results[v].append(fly(v, Path(tmp) / f"{v}-{r}", args.max_time_s))
                results[v][-1]["hook_s"] = HOOK_S["total"] - before
    med = {v: statistics.median(x["wall_s"] for x in results[v]) for v in variants}
    cpu = {v: statistics.median(x["cpu_s"] for x in results[v]) for v in variants}
    for v in variants:
        walls = ", ".join(f"{x['wall_s']:.2f}" for x in results[v])
        cpus = ", ".join(f"{x['cpu_s']:.2f}" for x in results[v])
        print(f"{v:9s} median wall {med[v]:.2f} s ({walls}); median CPU {cpu[v]:.2f} s ({cpus})")
    for name, m in (("wall", med), ("CPU", cpu)):
        print(f"{name:4s}: none / disabled = {m['none'] / m['disabled']:.3f} (viewer off: unchanged within noise); "
              f"save / none = {m['save'] / m['none']:.3f} -> viewer cost {100 * (m['save'] / m['none'] - 1):.1f} % "
              "(goal <= 15 %)")
    hook = statistics.median(x["hook_s"] for x in results["save"])
    imp = import_rerun_s()
    print(f"time inside the viewer's hooks (save): median {hook:.2f} s per run = {100 * hook / med['none']:.1f} % "
          f"of the no-viewer wall time; + import rerun once per process {imp:.2f} s -> "
          f"{100 * (hook + imp) / med['none']:.1f} % for a process that flies one run (goal <= 15 %)")
    print(f"flight.rrd: {results['save'][0]['rrd_bytes'] / 1e6:.1f} MB for {results['save'][0]['frames']} frames, "
          f"{results['save'][0]['replans']} replans")
    same = {(x["frames"], x["replans"], tuple(x["final"])) for v in variants for x in results[v]}
    print("same episode in every variant:", "yes" if len(same) == 1 else f"NO: {same}")
    return 0 if len(same) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
