"""Flying suites: Ray with 1 and 2 workers gives identical summaries; a simulated two-node cluster
runs episodes on both nodes; an episode that raises is an error row; Ctrl-C keeps finished
episodes (exit 130) and --resume flies only the rest."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

import mononav_core.bench.execute as execute
from mononav_core.bench.execute import comparable, read_rows, run_suite
from mononav_core.bench.suite import load_suite
from mononav_core.cli import main

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "benchmarks" / "smoke.yaml"

pytestmark = pytest.mark.slow


def summaries(out: Path) -> dict:
    return {(r["case"], r["variant"], r["seed"]): comparable(r["summary"]) for r in read_rows(out / "episodes.jsonl")}


def tiny_suite(tmp_path: Path, seeds, variants=None) -> Path:
    """Episodes of one simulated second: the machinery, not the flight, is under test."""
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({
        "base": str(REPO / "configs" / "default.yaml"),
        "set": ["run.max_time_s=1", "run.warm_start_plans=1"],
        "seeds": seeds,
        "cases": [{"family": "straight-hallway", "world": {"obstacles": []}}],
        "variants": variants or {"default": []},
    }))
    return path


def test_one_and_two_ray_workers_give_identical_summaries(tmp_path, capsys):
    one, two = tmp_path / "one", tmp_path / "two"
    assert main(["bench", str(SMOKE), "--workers", "1", "--out", str(one), "--no-progress", "--no-png"]) == 0
    assert main(["bench", str(SMOKE), "--workers", "2", "--out", str(two), "--no-progress", "--no-png"]) == 0
    a, b = summaries(one), summaries(two)
    assert len(a) == 2 and set(a) == set(b)
    assert all(s is not None and s["outcome"] != "error" for s in a.values())
    assert a == b  # every flight figure, timing fields aside
    assert (one / "report.md").exists() and (two / "report.json").exists()
    rows = read_rows(two / "episodes.jsonl")
    assert all(r["node"] for r in rows)  # they ran as Ray tasks
    assert "navigable  default" in capsys.readouterr().out


def test_smoke_suite_on_a_two_node_cluster_runs_on_both_nodes(tmp_path):
    from ray.cluster_utils import Cluster

    node = {"num_cpus": 1, "object_store_memory": 100 * 1024**2}
    cluster = Cluster(initialize_head=True, head_node_args={**node, "include_dashboard": False})
    try:
        cluster.add_node(**node)
        cluster.wait_for_nodes()
        rows, interrupted = run_suite(load_suite(SMOKE), tmp_path / "out", address=cluster.address, progress=False)
    finally:
        cluster.shutdown()
    assert not interrupted and len(rows) == 2
    assert all(r["outcome"] != "error" for r in rows), [r["failure"] for r in rows]
    assert len({r["node"] for r in rows}) == 2


def test_an_episode_that_raises_is_an_error_row_and_the_suite_goes_on(tmp_path):
    # A goal outside the world passes the config schema and fails when the run starts.
    suite = load_suite(tiny_suite(tmp_path, [0], {"bad-goal": ["run.goal_m=[100, 0, 0.4]"], "default": []}))
    rows, interrupted = run_suite(suite, tmp_path / "out", workers=0, progress=False)
    assert not interrupted
    by = {r["variant"]: r for r in rows}
    assert by["bad-goal"]["outcome"] == "error"
    assert "goal" in by["bad-goal"]["failure"] and "\n" not in by["bad-goal"]["failure"]
    assert by["default"]["outcome"] != "error" and by["default"]["summary"]["seed"] == 0
    assert len(read_rows(tmp_path / "out" / "episodes.jsonl")) == 2


def test_ctrl_c_keeps_finished_episodes_and_resume_flies_only_the_rest(tmp_path, monkeypatch, capsys):
    suite = tiny_suite(tmp_path, [0, 1, 2])
    out = tmp_path / "out"
    real = execute.run_episode
    flown = []

    def interrupt_on_second(task):
        if len(flown) == 1:
            raise KeyboardInterrupt
        flown.append(task["seed"])
        return real(task)

    monkeypatch.setattr(execute, "run_episode", interrupt_on_second)
    assert main(["bench", str(suite), "--workers", "0", "--out", str(out), "--no-progress", "--no-png"]) == 130
    assert "finish with --resume" in capsys.readouterr().err
    assert [r["seed"] for r in read_rows(out / "episodes.jsonl")] == [0]
    assert not (out / "report.md").exists()
    # Without --resume an existing results folder is refused (nothing is overwritten).
    assert main(["bench", str(suite), "--workers", "0", "--out", str(out), "--no-progress"]) == 2
    assert "pass --resume" in capsys.readouterr().err

    monkeypatch.setattr(execute, "run_episode", lambda task: (flown.append(task["seed"]), real(task))[1])
    assert main(["bench", str(suite), "--workers", "0", "--out", str(out), "--resume", "--no-progress", "--no-png"]) == 0
    assert flown == [0, 1, 2]  # seed 0 flew once
    rows = read_rows(out / "episodes.jsonl")
    assert sorted(r["seed"] for r in rows) == [0, 1, 2]
    assert json.loads((out / "report.json").read_text())["episodes"] == 3


def test_command_line_variant_keep_runs_and_the_paired_report(tmp_path, capsys):
    suite = tiny_suite(tmp_path, [3])
    out = tmp_path / "out"
    assert main(["bench", str(suite), "--workers", "0", "--out", str(out), "--no-progress", "--no-png", "--keep-runs",
                 "--variant", "default", "--variant", "short:run.max_time_s=0.5"]) == 0
    rows = {r["variant"]: r for r in read_rows(out / "episodes.jsonl")}
    assert set(rows) == {"default", "short"}
    assert rows["short"]["overrides"][-2:] == ["run.max_time_s=0.5", "seed=3"]
    # Half the flight time covers less ground: the variant's override reached the episode.
    assert rows["short"]["summary"]["distance_m"] < rows["default"]["summary"]["distance_m"]
    for r in rows.values():
        run_dir = Path(r["run_dir"])
        assert run_dir == out / "runs" / "straight-hallway" / r["variant"] / "seed-3"
        assert json.loads((run_dir / "summary.json").read_text())["seed"] == 3
    md = (out / "report.md").read_text()
    assert "Paired: `short` minus `default` (1 (case, seed) pairs flown by both)" in md
    manifest = json.loads((out / "suite.json").read_text())
    assert manifest["variant_overrides"]["short"] == ["run.max_time_s=0.5"]
