"""Fly a suite's episodes (one Ray task each, or in this process) and stream them to episodes.jsonl.

One JSON line per finished episode: ``case``, ``family``, ``expect``, ``variant``, ``seed``,
``overrides`` (everything that made its config), ``outcome``, ``summary`` (the run summary, null
when the episode raised), ``failure`` (the one-line reason, or null), ``wall_s``, ``node``.
A line is written and flushed as soon as its episode ends, so an interrupted suite keeps all of
them and ``--resume`` flies only the rest.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Optional

from ..errors import ConfigError, MonoNavError
from .suite import Episode, Suite

EPISODES_FILE = "episodes.jsonl"
MANIFEST_FILE = "suite.json"
def is_timing_key(key: str) -> bool:
    """Summary fields that measure the machine, not the flight (``wall_time_s``, ``timings_ms``,
    ``plan_time_median_ms``, ...): left out when runs are compared."""
    return key.endswith("_ms") or "wall" in key


def comparable(summary):
    """The summary without its timing fields, at any depth: equal for the same episode on any
    machine and worker count."""
    if isinstance(summary, dict):
        return {k: comparable(v) for k, v in summary.items() if not is_timing_key(str(k))}
    if isinstance(summary, list):
        return [comparable(v) for v in summary]
    return summary


def one_line(exc: BaseException) -> str:
    text = str(exc) if isinstance(exc, MonoNavError) else f"{type(exc).__name__}: {exc}"
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__


def episode_task(episode: Episode, suite: Suite, run_root: Optional[Path]) -> dict:
    """Everything a worker needs, as plain data (it crosses process and machine boundaries)."""
    run_dir = None
    if run_root is not None:
        run_dir = str(Path(run_root) / episode.case / episode.variant / f"seed-{episode.seed}")
    return {
        "case": episode.case, "family": episode.family, "expect": episode.expect,
        "variant": episode.variant, "seed": episode.seed, "overrides": list(episode.overrides),
        "base": suite.base, "base_dir": str(suite.base_path.parent), "source": str(suite.source),
        "run_dir": run_dir,
    }


def run_episode(task: dict) -> dict:
    """Fly one episode; never raises for an episode's failure (it becomes an ``error`` row)."""
    from ..config import apply_overrides, resolve_config
    from ..plugins import PluginRegistry
    from ..runner import execute_run

    row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
    t0 = time.perf_counter()
    summary, failure = None, None
    try:
        where = f"{task['source']}: case {task['case']!r}, variant {task['variant']!r}, seed {task['seed']}"
        registry = PluginRegistry()
        data = apply_overrides(task["base"], task["overrides"], source=where)
        config = resolve_config(data, registry, source=where, config_dir=Path(task["base_dir"]))
        run_dir = Path(task["run_dir"]) if task.get("run_dir") else None
        summary, _ = execute_run(config, registry, run_dir, progress=False)
        summary = json.loads(json.dumps(summary, default=str))  # plain JSON types, as written
        if summary.get("outcome") == "error":
            failure = summary.get("error") or "error"
    except Exception as exc:  # an episode's failure, reported; Ctrl-C passes
        failure = one_line(exc)
    row.update(
        outcome=summary["outcome"] if summary is not None else "error",
        summary=summary, failure=failure, wall_s=round(time.perf_counter() - t0, 3),
        node=None, pid=os.getpid(), run_dir=task.get("run_dir"),
    )
    return row


def _ray_episode(task: dict) -> dict:
    import ray

    row = run_episode(task)
    row["node"] = ray.get_runtime_context().get_node_id()
    return row


def read_rows(path: Path) -> list[dict]:
    """Rows of an episodes.jsonl; a torn last line (the process was killed mid-write) is ignored."""
    rows = []
    if not path.exists():
        return rows
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(row, dict) or not {"case", "variant", "seed"} <= set(row):
                raise ConfigError(f"{path}:{n}: not an episode row (expected case, variant, seed, summary)")
            rows.append(row)
    return rows


def row_key(row: dict) -> tuple[str, str, int]:
    return (row["case"], row["variant"], int(row["seed"]))


class _Progress:
    """tqdm bar: done/total, ETA, running goal / collision / error rates."""

    def __init__(self, total: int, initial_rows: list[dict], enabled: bool):
        self.counts = {"n": 0, "goal_reached": 0, "collision": 0, "error": 0}
        for row in initial_rows:
            self._count(row)
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=len(initial_rows), unit="ep", dynamic_ncols=True, smoothing=0.1)
            self._postfix()

    def _count(self, row):
        self.counts["n"] += 1
        if row["outcome"] in self.counts:
            self.counts[row["outcome"]] += 1

    def _postfix(self):
        n = max(self.counts["n"], 1)
        self.bar.set_postfix_str(
            f"goal {self.counts['goal_reached'] / n:.2f} collision {self.counts['collision'] / n:.2f} errors {self.counts['error']}",
            refresh=False)

    def update(self, row):
        self._count(row)
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _manifest(suite: Suite, existing: Optional[dict]) -> dict:
    planned = {json.dumps([e.case, e.variant, e.seed]) for e in suite.episodes}
    cases = {e.case: {"family": e.family, "expect": e.expect} for e in suite.episodes}
    if existing:
        planned |= {json.dumps(k) for k in existing.get("episodes", [])}
        cases = {**existing.get("cases", {}), **cases}
        order = existing.get("variants", []) + [v for v in suite.variants if v not in existing.get("variants", [])]
        sets = {**existing.get("variant_overrides", {}), **{k: list(v) for k, v in suite.variant_sets.items()}}
    else:
        order = list(suite.variants)
        sets = {k: list(v) for k, v in suite.variant_sets.items()}
    return {
        "suite": suite.name, "source": str(suite.source), "base": str(suite.base_path),
        "variants": order, "variant_overrides": sets, "cases": cases,
        "episodes": sorted(json.loads(k) for k in planned),
    }


def _ray_init(workers: Optional[int], address: Optional[str]):
    try:
        import ray
    except ImportError:
        raise ConfigError("mononav bench needs Ray: pip install 'mononav[bench]' (or --workers 0 to fly in this process)") from None
    quiet = dict(include_dashboard=False, log_to_driver=False, configure_logging=True, logging_level="ERROR")
    if address:
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=True, logging_level="ERROR")
        except Exception as exc:
            raise ConfigError(f"--address {address}: cannot join the Ray cluster ({one_line(exc)})") from None
    else:
        try:
            # Episodes pass small dicts: a small object store suits small machines and CI.
            ray.init(num_cpus=workers or os.cpu_count() or 1, object_store_memory=100 * 1024**2, **quiet)
        except Exception as exc:
            raise MonoNavError(f"cannot start a local Ray instance ({one_line(exc)}); --workers 0 flies without Ray") from None
    return ray


def run_suite(
    suite: Suite,
    out_dir: Path,
    workers: Optional[int] = None,
    address: Optional[str] = None,
    resume: bool = False,
    keep_runs: bool = False,
    progress: bool = True,
) -> tuple[list[dict], bool]:
    """Fly every episode not yet recorded in ``out_dir``; returns (rows of this suite, interrupted).

    ``workers`` 0 flies in this process (no Ray: for debugging); otherwise a local Ray instance
    with that many CPUs (default all), or the cluster at ``address`` ("auto" or HOST:PORT)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jsonl = out_dir / EPISODES_FILE
    old = read_rows(jsonl)
    if old and not resume:
        raise ConfigError(f"{jsonl}: already holds {len(old)} episodes; pass --resume to finish the suite, or another --out")
    wanted = {e.key: e for e in suite.episodes}
    done = {}
    for row in old:
        key = row_key(row)
        ep = wanted.get(key)
        if ep is not None and list(ep.overrides) != list(row.get("overrides", [])):
            raise ConfigError(f"{jsonl}: episode {key} was flown with other overrides than {suite.source} gives now; use another --out")
        done[key] = row
    manifest_path = out_dir / MANIFEST_FILE
    existing = json.loads(manifest_path.read_text()) if resume and manifest_path.exists() else None
    manifest_path.write_text(json.dumps(_manifest(suite, existing), indent=1))
    todo = [e for e in suite.episodes if e.key not in done]
    mine = [done[k] for k in wanted if k in done]
    bar = _Progress(len(suite.episodes), mine, progress)
    run_root = out_dir / "runs" if keep_runs else None
    tasks = [episode_task(e, suite, run_root) for e in todo]
    interrupted = False
    with open(jsonl, "a") as f:
        if old and jsonl.read_text()[-1:] not in ("", "\n"):
            f.write("\n")  # after a torn line

        def record(row):
            if row.get("outcome") == "interrupted":
                # A signal reached the episode (Ctrl-C): it is no result; the suite stops here.
                raise KeyboardInterrupt
            f.write(json.dumps(row) + "\n")
            f.flush()
            mine.append(row)
            bar.update(row)

        try:
            if workers == 0 and not address:
                for task in tasks:
                    record(run_episode(task))
            elif tasks:
                _run_on_ray(tasks, workers, address, record)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
    return mine, interrupted


RAY_EPISODES_PER_WORKER = 8


def _run_on_ray(tasks: list[dict], workers: Optional[int], address: Optional[str], record) -> None:
    ray = _ray_init(workers, address)
    try:
        # SPREAD: episodes go to every node of a cluster; no retries: a crash is an error row.
        # max_calls: a worker process is replaced after that many episodes. Measured 2026-12-20:
        # inside Ray workers, rrtstar episodes grew the worker by ~0.35 GB each (7 GB after ~20 on
        # a 24 GB machine, then Ray's OOM killer ended one as an error row); the same episodes in
        # one plain process did not grow. The cause is not found; recycling bounds the memory
        # for one worker start per RAY_EPISODES_PER_WORKER episodes.
        remote = ray.remote(num_cpus=1, max_retries=0, scheduling_strategy="SPREAD",
                            max_calls=RAY_EPISODES_PER_WORKER)(_ray_episode)
        capacity = max(1, int(ray.cluster_resources().get("CPU", 1)))
        queue = list(tasks)
        pending: dict = {}
        while queue or pending:
            # A bounded window (2 per CPU) keeps a 10,000-episode sweep's bookkeeping small.
            while queue and len(pending) < 2 * capacity:
                task = queue.pop(0)
                pending[remote.remote(task)] = task
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                task = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # the worker died (killed, out of memory): an error row
                    row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
                    row.update(outcome="error", summary=None, failure=f"worker failed: {one_line(exc)}",
                               wall_s=None, node=None, pid=None, run_dir=task.get("run_dir"))
                record(row)
    except KeyboardInterrupt:
        for ref in list(pending):
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        raise
    finally:
        ray.shutdown()
