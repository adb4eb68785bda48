"""The reliability suite, bench part (issue 24 N6 N8 N16 N20 N22 N32 N33 and item 5, issue 26
items 6 and 8): ``mononav bench`` as hardened as ``mononav run``.

Most tests fly nothing: ``run_episode`` is replaced by a function returning a finished row at
once (the results folder, not the flight, is under test). The signal tests fly tiny toy-plugin
episodes in a subprocess, one of which hangs inside its depth plugin (an injected ``hang``
fault) while the test signals; the Ray ones are marked slow."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import mononav_core.bench.execute as execute
from mononav_core.bench import cluster
from mononav_core.bench.execute import LOCK_FILE, OutLock, episode_run_dir, read_rows
from mononav_core.bench.suite import MAX_EPISODES, MAX_SEEDS, Episode, load_suite
from mononav_core.cli import main
from mononav_core.errors import ConfigError
from reliability_helpers import (check_safe_ending, cli_env, csv_rows, fill_up, sim_config, small_tmpfs, start_cli, wait_for,
                                 write_config)

REPO = Path(__file__).resolve().parents[1]
ENOSPC = "No space left on device"


def suite_file(folder: Path, seeds=(0,), cases=None, variants=None, base=None, **top) -> Path:
    """A suite on configs/default.yaml (fast tests: nothing flies) or on ``base``."""
    folder.mkdir(parents=True, exist_ok=True)
    body = {"base": str(base or REPO / "configs" / "default.yaml"), "set": ["run.max_time_s=1"], "seeds": list(seeds),
            "cases": cases or [{"family": "straight-hallway", "world": {"obstacles": []}}],
            "variants": variants or {"default": []}, **top}
    path = folder / "suite.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def finished_row(task: dict, outcome: str = "timeout") -> dict:
    row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
    row.update(outcome=outcome, summary={"outcome": outcome, "progress_to_goal": 0.5, "collisions": 0,
                                         "min_clearance_m": 0.4},
               failure=None, wall_s=0.01, node=None, pid=os.getpid(), run_dir=task.get("run_dir"))
    return row


@pytest.fixture
def no_flight(monkeypatch):
    """Episodes end at once with a timeout row; returns the list of flown (case, variant, seed)."""
    flown = []

    def fake(task):
        flown.append((task["case"], task["variant"], task["seed"]))
        return finished_row(task)

    monkeypatch.setattr(execute, "run_episode", fake)
    return flown


def bench(*args) -> list[str]:
    return ["bench", *map(str, args), "--workers", "0", "--no-progress", "--no-png"]


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("mononav: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def jsonl_is_whole_rows(path: Path) -> list[dict]:
    """Every line a complete row, the file ending with a newline (or empty)."""
    data = path.read_bytes()
    assert not data or data.endswith(b"\n"), data[-80:]
    rows = [json.loads(line) for line in data.decode().splitlines()]
    assert all({"case", "variant", "seed", "outcome"} <= set(r) for r in rows)
    return rows


# ---------- the console line (issue 26 item 6) ----------

def test_console_line_shows_every_outcome_class(tmp_path, capsys):
    task = {"case": "hall", "family": "straight-hallway", "expect": "goal", "variant": "default", "overrides": []}
    outcomes = ["goal_reached", "stopped", "timeout", "timeout", "collision", "error"]
    with open(tmp_path / "episodes.jsonl", "w") as f:
        for seed, outcome in enumerate(outcomes):
            f.write(json.dumps(finished_row({**task, "seed": seed}, outcome)) + "\n")
    assert main(["bench", "report", str(tmp_path), "--no-png"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("navigable"))
    for word in ("goal=0.17", "stopped=0.17", "timeout=0.33", "collision=0.17", "error=0.17"):
        assert word in line, line


# ---------- N33: bounded suites ----------

@pytest.mark.parametrize("change, message", [
    ({"seeds": 1_000_000}, rf"seeds: at most {MAX_SEEDS} seeds a case, got 1000000"),
    ({"seeds": {"start": 10, "count": 1_000_000}}, rf"seeds: at most {MAX_SEEDS} seeds a case \(count\)"),
    ({"cases": [{"family": "straight-hallway", "seeds": 2_000_000}]}, rf"cases\[0\].seeds: at most {MAX_SEEDS} seeds"),
    ({"seeds": {"count": 400}, "variants": {f"v{i}": [] for i in range(300)}},
     rf"120000 episodes \(1 cases x 300 variants x seeds\); at most {MAX_EPISODES} a suite"),
])
def test_suite_size_is_bounded(tmp_path, change, message):
    path = suite_file(tmp_path)
    body = {**yaml.safe_load(path.read_text()), **change}
    path.write_text(yaml.safe_dump(body))
    with pytest.raises(ConfigError, match=message) as info:
        load_suite(path, check=False)
    assert "\n" not in str(info.value)


def test_a_huge_suite_is_one_line_from_the_cli(tmp_path, capsys, no_flight):
    path = suite_file(tmp_path)
    path.write_text(yaml.safe_dump({**yaml.safe_load(path.read_text()), "seeds": 1000000}))
    assert main(bench(path, "--out", tmp_path / "out")) == 2
    assert f"at most {MAX_SEEDS} seeds a case" in one_line_error(capsys)
    assert not no_flight and not (tmp_path / "out").exists()


def test_a_suite_file_listing_a_million_seeds_is_refused_unread(tmp_path, capsys, no_flight):
    # 24 N33 as a hostile user writes it: the seeds spelt out, 8-9 MB of YAML that took 92 s to parse
    # before its size was bounded. The limit is on the file, so it holds for every config file.
    path = suite_file(tmp_path)
    body = yaml.safe_load(path.read_text())
    path.write_text(yaml.safe_dump(body) + "seeds: [" + ", ".join(map(str, range(1_000_000))) + "]\n")
    assert path.stat().st_size > 4 * 2**20
    assert main(bench(path, "--out", tmp_path / "out")) == 2
    line = one_line_error(capsys)
    assert str(path) in line and "MiB, larger than any config or suite file" in line
    assert not no_flight and not (tmp_path / "out").exists()


# ---------- N8: names are one path component ----------

@pytest.mark.parametrize("change, key", [
    ({"cases": [{"family": "straight-hallway", "name": "../../escaped"}]}, r"cases\[0\].name: '../../escaped'"),
    ({"cases": [{"family": "straight-hallway", "name": "/tmp/absolute"}]}, r"cases\[0\].name: '/tmp/absolute'"),
    ({"cases": [{"family": "straight-hallway", "name": "a/b"}]}, r"cases\[0\].name: 'a/b'"),
    ({"variants": {"..": []}}, r"variants: '\.\.'"),
    ({"variants": {"../../x": []}}, r"variants: '\.\./\.\./x'"),
    ({"name": "../../etc"}, r"name: '\.\./\.\./etc'"),
])
def test_names_that_are_not_one_folder_name_are_refused(tmp_path, change, key):
    path = suite_file(tmp_path)
    path.write_text(yaml.safe_dump({**yaml.safe_load(path.read_text()), **change}))
    with pytest.raises(ConfigError, match=key + r": expected one folder name of letters, digits and _\.\+-"):
        load_suite(path, check=False)


def test_keep_runs_never_writes_outside_out(tmp_path, capsys, no_flight):
    suite = suite_file(tmp_path / "s")
    assert main(bench(suite, "--out", tmp_path / "out", "--keep-runs", "--variant", "../../../escaped:run.max_time_s=1")) == 2
    assert "--variant '../../../escaped:run.max_time_s=1': expected NAME" in one_line_error(capsys)
    assert not no_flight and not list(tmp_path.rglob("escaped"))
    # An episode made any other way is checked where its folder is named.
    with pytest.raises(ConfigError, match=r"case name '\.\./x'"):
        episode_run_dir(tmp_path / "out" / "runs", Episode("../x", "f", "goal", "default", 0, ()))
    assert episode_run_dir(tmp_path / "runs", Episode("c", "f", "goal", "v", 3, ())) == tmp_path / "runs" / "c" / "v" / "seed-3"


# ---------- N16: one bench per results folder ----------

HOLD_LOCK = ("import sys, time\nfrom mononav_core.bench.execute import OutLock\n"
             "with OutLock(sys.argv[1]):\n    print('locked', flush=True)\n    time.sleep(600)\n")


def test_a_second_bench_into_one_folder_is_refused_naming_the_holder(tmp_path, capsys, no_flight):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out)], stdout=subprocess.PIPE, text=True, env=cli_env())
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(bench(suite_file(tmp_path), "--out", out)) == 2
        line = one_line_error(capsys)
        assert f"{out}: in use by another `mononav bench` (pid {holder.pid}" in line, line
        assert not no_flight and not (out / "episodes.jsonl").exists()
    finally:
        holder.kill()
        holder.wait()
    # The holder died without releasing anything: its lock (and its pid in the file) is stale.
    assert (out / LOCK_FILE).read_text().strip() == str(holder.pid)
    assert main(bench(suite_file(tmp_path), "--out", out)) == 0
    assert no_flight == [("straight-hallway", "default", 0)]
    assert (out / LOCK_FILE).read_text() == ""  # released: no pid left behind


def test_the_lock_is_exclusive_within_one_process_too(tmp_path):
    with OutLock(tmp_path):
        with pytest.raises(ConfigError, match=rf"in use by another `mononav bench` \(pid {os.getpid()}"):
            with OutLock(tmp_path):
                pass
    with OutLock(tmp_path):  # released on exit
        pass


# ---------- N22: bad --out, damaged results files ----------

def test_out_that_is_a_file_or_cannot_be_made_is_one_line(tmp_path, capsys, no_flight):
    suite = suite_file(tmp_path / "s")
    afile = tmp_path / "afile"
    afile.write_text("notes")
    assert main(bench(suite, "--out", afile)) == 2
    assert f"--out {afile}: exists and is not a folder" in one_line_error(capsys)
    assert main(bench(suite, "--out", afile / "sub")) == 2
    assert f"--out {afile / 'sub'}: cannot create the results folder" in one_line_error(capsys)
    assert main(bench(suite, "--out", "/proc/mononav-bench")) == 2
    assert "--out /proc/mononav-bench: cannot create the results folder" in one_line_error(capsys)
    assert afile.read_text() == "notes" and not no_flight


ROW = json.dumps({"case": "hall", "variant": "default", "seed": 0, "outcome": "timeout", "summary": {},
                  "overrides": []})  # a case the resumed suite does not have: only the file's damage matters


@pytest.mark.parametrize("name, content, message", [
    ("episodes.jsonl", None, "episodes.jsonl: is a folder, expected the episodes file"),
    ("episodes.jsonl", b"\xff\xfe\x00garbage\n" + ROW.encode() + b"\n", "episodes.jsonl:1: not UTF-8 text (byte 0xff)"),
    ("episodes.jsonl", (ROW + "\n{not json\n" + ROW + "\n").encode(), "episodes.jsonl:2: not a JSON episode row"),
    ("episodes.jsonl", b"[1, 2, 3]\n", "episodes.jsonl:1: not an episode row"),
    ("episodes.jsonl", ROW.replace('"seed": 0', '"seed": "zero"').encode() + b"\n", "episodes.jsonl:1: seed: expected an integer"),
    ("episodes.jsonl", ROW.replace('"summary": {}', '"summary": [1]').encode() + b"\n",
     "episodes.jsonl:1: summary: expected a JSON object or null"),
    ("episodes.jsonl", b"[" * 100000 + b"\n", "episodes.jsonl:1: not a JSON episode row (nested too deeply)"),
    ("suite.json", b"{\"suite\": ", "suite.json: not JSON (Expecting value at line 1)"),
    ("suite.json", b"[1, 2]", "suite.json: expected a JSON object (the suite manifest), got list"),
    ("suite.json", b"{\"episodes\": [[\"a\", \"b\"]]}", "suite.json: episodes: expected [case, variant, seed] triples"),
    ("suite.json", b"{\"variants\": \"default\"}", "suite.json: variants: expected a list, got str"),
    ("suite.json", b"\xff\xfe", "suite.json: not UTF-8 text (byte 0xff at offset 0)"),
    ("suite.json", None, "suite.json: is a folder, expected the suite manifest"),
])
def test_damaged_results_files_are_one_line_naming_the_file(tmp_path, capsys, no_flight, name, content, message):
    out = tmp_path / "out"
    out.mkdir()
    if name != "episodes.jsonl":
        (out / "episodes.jsonl").write_text(ROW + "\n")
    if content is None:
        (out / name).mkdir()
    else:
        (out / name).write_bytes(content)
    assert main(["bench", "report", str(out), "--no-png"]) == 2
    assert message in one_line_error(capsys)
    assert main(bench(suite_file(tmp_path), "--out", out, "--resume")) == 2  # and before flying a resume
    assert message in one_line_error(capsys)
    assert not no_flight


def test_a_torn_last_row_is_cut_before_the_next_is_appended(tmp_path, no_flight):
    out = tmp_path / "out"
    out.mkdir()
    suite = suite_file(tmp_path, seeds=[0, 1])
    first, second = (finished_row(execute.episode_task(e, load_suite(suite, check=False), None))
                     for e in load_suite(suite, check=False).episodes)
    (out / "episodes.jsonl").write_text(json.dumps(first) + "\n" + json.dumps(second)[:40])  # killed mid-row
    assert main(bench(suite, "--out", out, "--resume")) == 0
    assert no_flight == [("straight-hallway", "default", 1)]
    assert [r["seed"] for r in jsonl_is_whole_rows(out / "episodes.jsonl")] == [0, 1]


# ---------- N6: a full disk ----------

@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB tmpfs; ``fill()`` fills it to the last byte, ``free()`` empties the filler again."""
    with small_tmpfs(tmp_path / "disk", "1m") as disk:

        class Disk:
            path = disk

            @staticmethod
            def fill():
                fill_up(disk)

            @staticmethod
            def free():
                for p in disk.glob("filler-*"):
                    p.unlink()

        yield Disk


def test_disk_full_mid_bench_keeps_every_finished_row(tmp_path, small_disk, monkeypatch, capsys):
    out = small_disk.path / "out"
    suite = suite_file(tmp_path, seeds=[0, 1, 2])

    def fills_the_disk_after_the_first(task):
        if task["seed"] == 1:
            small_disk.fill()
        row = finished_row(task)
        row["summary"]["notes"] = "x" * 9000  # more than the page the first row left: the append needs room
        return row

    monkeypatch.setattr(execute, "run_episode", fills_the_disk_after_the_first)
    assert main(bench(suite, "--out", out)) == 1
    line = one_line_error(capsys)
    assert line == (f"mononav: error: {out / 'episodes.jsonl'}: cannot record episode straight-hallway/default/seed 1 "
                    f"({ENOSPC}); the 1 episodes before it are kept: make room and finish with --resume"), line
    assert [r["seed"] for r in jsonl_is_whole_rows(out / "episodes.jsonl")] == [0]
    assert not (out / "report.json").exists() and not list(out.glob(".*.tmp*"))
    small_disk.free()
    monkeypatch.setattr(execute, "run_episode", finished_row)
    assert main(bench(suite, "--out", out, "--resume")) == 0
    assert [r["seed"] for r in jsonl_is_whole_rows(out / "episodes.jsonl")] == [0, 1, 2]
    assert json.loads((out / "report.json").read_text())["episodes"] == 3


def test_disk_full_writing_the_reports_never_leaves_a_torn_report(tmp_path, small_disk, capsys):
    out = small_disk.path / "out"
    out.mkdir()
    task = {"case": "hall", "family": "straight-hallway", "expect": "goal", "variant": "default", "overrides": []}
    (out / "episodes.jsonl").write_text("".join(json.dumps(finished_row({**task, "seed": s})) + "\n" for s in range(3)))
    assert main(["bench", "report", str(out), "--no-png"]) == 0
    before = (out / "report.json").read_text()
    with open(out / "episodes.jsonl", "a") as f:
        f.write(json.dumps(finished_row({**task, "seed": 3})) + "\n")
    capsys.readouterr()
    small_disk.fill()
    assert main(["bench", "report", str(out), "--no-png"]) == 1
    line = one_line_error(capsys)
    assert f"{out / 'report.json'}: cannot write the report ({ENOSPC}); every episode is kept in" in line, line
    assert (out / "report.json").read_text() == before  # the previous report, whole
    assert not list(out.glob(".*.tmp*"))


def test_disk_full_before_the_bench_is_one_line(tmp_path, small_disk, capsys, no_flight):
    small_disk.fill()
    assert main(bench(suite_file(tmp_path), "--out", small_disk.path / "out")) in (1, 2)
    assert ENOSPC in one_line_error(capsys)
    assert not no_flight


@pytest.mark.slow
def test_disk_full_with_keep_runs_flown_episodes(tmp_path, small_disk):
    """Real episodes whose run folders fill the disk: no traceback, every row whole, no zero-byte report."""
    base = write_config(tmp_path, sim_config(run={"max_time_s": 2}))
    suite = suite_file(tmp_path, seeds=[0, 1, 2], base=base, set=[])
    out = small_disk.path / "out"
    proc = start_cli(*bench(suite, "--out", out, "--keep-runs"))
    _, err = proc.communicate(timeout=600)
    assert "Traceback" not in err and proc.returncode in (0, 1), (proc.returncode, err)
    rows = jsonl_is_whole_rows(out / "episodes.jsonl")
    if proc.returncode == 1:
        assert err.strip().splitlines()[-1].startswith("mononav: error: ") and ENOSPC in err, err
    report = out / "report.json"
    assert not report.exists() or json.loads(report.read_text())["episodes"] == len(rows)


# ---------- N20: signals ----------

HANG_AT_FRAME = 8  # the depth plugin hangs there (the simulator's first frame is 4)


def signal_suite(tmp_path: Path, kind: str = "hang") -> Path:
    """Two cases: 'quick' flies one simulated second; 'hang' hangs in its depth plugin (``hang``:
    blocked in one call; ``slow``: each depth call 200 times as long, still flying)."""
    base = write_config(tmp_path, sim_config(run={"max_time_s": 1}))
    hang = f"faults=[{{target: depth, kind: {kind}, at_frame: {HANG_AT_FRAME}" + (", factor: 200}]" if kind == "slow" else "}]")
    return suite_file(tmp_path, base=base, set=[], cases=[
        {"name": "quick", "family": "straight-hallway"},
        {"name": "hang", "family": "straight-hallway", "set": [hang, "run.max_time_s=60"]},
    ])


def start_and_wait_for_the_hang(tmp_path, *extra):
    out = tmp_path / "out"
    proc = start_cli(*bench(signal_suite(tmp_path), "--out", out, "--keep-runs"), *extra)
    run_dir = out / "runs" / "hang" / "default" / "seed-0"
    wait_for(lambda: len(csv_rows(run_dir / "frames.csv")) >= 3, timeout_s=300, proc=proc)
    time.sleep(0.5)  # inside the hang
    return proc, out, run_dir


def ray_env() -> dict:
    # The shared test machine runs near its memory limit: Ray's OOM killer would end the episode
    # under test as an error row; these tests are about signals.
    return {**cli_env(), "RAY_memory_monitor_refresh_ms": "0"}


def descendants(pid: int) -> list:
    import psutil

    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def still_running(procs) -> list:
    import psutil

    alive = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p)
        except psutil.NoSuchProcess:
            pass
    return alive


def test_sigterm_with_workers_0_lands_the_episode_in_flight(tmp_path):
    proc, out, run_dir = start_and_wait_for_the_hang(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143 and "Traceback" not in err, (proc.returncode, err)
    assert "interrupted by SIGTERM; 1 of 2 episodes kept" in err, err
    saved = check_safe_ending(run_dir)  # hovered, landed, saved
    assert saved["outcome"] == "interrupted" and "SIGTERM" in saved["reason"]
    assert [r["case"] for r in jsonl_is_whole_rows(out / "episodes.jsonl")] == ["quick"]


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_a_signal_on_ray_lands_the_episode_and_ends_every_ray_process(tmp_path, sig):
    """The driver stops the episode through its stop flag (24 N20 on Ray: ``ray.cancel`` without
    force once aborted Ray's driver core worker under load, in task_manager.cc, when the
    cancelled episode returned its landed result); only unfinished episodes are force-cancelled."""
    out = tmp_path / "out"
    # In flight, not blocked: the episode reaches its safe points (a blocked one is forced later).
    proc = subprocess.Popen([sys.executable, "-m", "mononav_core.cli", "bench", str(signal_suite(tmp_path, "slow")),
                             "--workers", "1", "--out", str(out), "--keep-runs", "--no-progress", "--no-png"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ray_env())
    run_dir = out / "runs" / "hang" / "default" / "seed-0"
    wait_for(lambda: len(csv_rows(run_dir / "frames.csv")) >= 3, timeout_s=900, proc=proc)  # Ray's start on a loaded machine
    time.sleep(0.5)
    ray_processes = descendants(proc.pid)
    assert ray_processes  # the local Ray instance: GCS, raylet, the worker flying 'hang'
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + getattr(signal, sig), (proc.returncode, err)
    assert "Traceback" not in err and f"{sig} received at time" not in err, err  # no native stack dump
    wait_for(lambda: not still_running(ray_processes), timeout_s=60)
    saved = check_safe_ending(run_dir, frame_in_flight=True)  # the worker's loop landed and saved on the stop flag
    assert saved["outcome"] == "interrupted" and sig in saved["reason"], saved  # named by the driver's signal
    assert [r["case"] for r in jsonl_is_whole_rows(out / "episodes.jsonl")] == ["quick"]


def watcher_threads() -> list:
    import threading

    return [t for t in threading.enumerate() if t.name == "mononav-stop-flag"]


def test_the_stop_flag_ends_the_episode_at_its_next_safe_point_naming_the_drivers_signal():
    """24 N20 on Ray: the driver stops its episodes through a flag they poll (a StopFlag actor),
    not ``ray.cancel`` without force. The worker's watcher thread, once the flag names a signal,
    has the episode's guard end it at its next safe point with that signal, and stops with the
    episode. Here the flag is a plain callable (no Ray). No signal is sent: in this process."""
    from mononav_core.bench.ray_flight import StopWatcher
    from mononav_core.signals import RunInterrupted

    flag, asked, done = {"signal": None}, [], []

    def poll():
        asked.append(time.monotonic())
        return flag["signal"]

    with execute.CancelGuard(safe_point_s=60) as guard:
        points = execute.SafePoints(guard)
        with pytest.raises(RunInterrupted) as info:
            with StopWatcher(guard, poll, interval_s=0.02) as watcher:
                for i in range(2000):
                    time.sleep(0.005)  # work between safe points
                    done.append(i)
                    if i == 10:
                        flag["signal"] = "SIGHUP"  # the driver got SIGHUP
                    points.mononav_step(None, None)
        assert not watcher.thread.is_alive() and not watcher_threads()
    assert info.value.signal_name == "SIGHUP" and guard.received == ["SIGHUP"], (info.value, guard.received)
    assert 10 < len(done) < 2000 and asked

    # Not set: the episode flies to its end and the watcher stops with it (a worker flies several
    # episodes); a flag that fails (its driver gone) ends the watching quietly, the episode flies on.
    for failing in (False, True):
        def quiet():
            if failing:
                raise ConnectionError("the driver is gone")
            return None

        with execute.CancelGuard(safe_point_s=60) as guard:
            points = execute.SafePoints(guard)
            with StopWatcher(guard, quiet, interval_s=0.02) as watcher:
                for _ in range(20):
                    time.sleep(0.005)
                    points.mononav_step(None, None)
            assert not watcher.thread.is_alive() and guard.pending is None and not guard.received
        assert not watcher_threads()
    guard.request_stop("SIGTERM")  # after the episode: ignored
    assert guard.pending is None


CANCEL_AT_SAFE_POINT = """
import os, signal, sys, time
from mononav_core.bench.execute import CancelGuard, SafePoints
from mononav_core.signals import RunInterrupted
done = []
with CancelGuard(safe_point_s=float(sys.argv[1])) as guard:
    points = SafePoints(guard)
    try:
        os.kill(os.getpid(), signal.SIGINT)  # a signal in the worker's main thread (Ctrl-C at a terminal)
        for i in range(40):
            time.sleep(0.05)  # work between safe points: never cut by the cancel
            done.append(i)
            if sys.argv[2] == "steps":
                points.mononav_step(None, None)  # a step's hooks have run: the cancel lands here
        print("not interrupted", len(done))
    except RunInterrupted as exc:
        print("interrupted", exc.signal_name, len(done))
"""


@pytest.mark.parametrize("steps, expected", [("steps", "interrupted SIGINT 1"), ("blocked", "interrupted SIGINT")])
def test_a_ray_cancel_ends_the_episode_at_its_next_safe_point(steps, expected):
    """24 N20: on Ray a signal reaches the worker at any Python instruction; the episode's guard
    notes it (as it notes the driver's stop flag) and ends the flight after the next step's or
    frame's hooks (its files consistent), or, when none comes in time (a plugin blocked in one
    call), where it is. In a child process: it signals itself."""
    done = subprocess.run([sys.executable, "-c", CANCEL_AT_SAFE_POINT, "0.5", steps], capture_output=True, text=True,
                          timeout=120, env=cli_env())
    out = done.stdout.strip()
    assert done.returncode == 0 and (out == expected if steps == "steps" else out.startswith(expected)), (out, done.stderr)
    if steps == "blocked":
        assert 0 < int(out.split()[-1]) < 40, out  # interrupted by the time limit, mid-work


ROW_UNDER_SIGNAL = """
import os, signal, sys
import mononav_core.bench.execute as execute
from pathlib import Path
log = execute.RowLog(Path(sys.argv[1]))
real_write, written = os.write, []
def write_then_signal(fd, data):
    if fd == log.fd and not written:
        written.append(len(data))
        os.kill(os.getpid(), signal.SIGINT)  # held until the row is complete
        return real_write(fd, bytes(data)[: len(data) // 2])  # a short write: the rest follows
    return real_write(fd, data)
execute.os.write = write_then_signal
try:
    log.append({"case": "c", "variant": "v", "seed": 0, "outcome": "timeout", "summary": {}}, kept=0)
except KeyboardInterrupt:
    print("interrupted after the row")
log.close()
"""


def test_rows_are_written_whole_with_signals_held(tmp_path):
    """A signal that arrives while a row is being written is delivered after the row is whole.
    In a child process: a plain Python main thread with Python's own Ctrl-C handler (a test
    runner's worker process may handle SIGINT its own way)."""
    path = tmp_path / "episodes.jsonl"
    done = subprocess.run([sys.executable, "-c", ROW_UNDER_SIGNAL, str(path)], capture_output=True, text=True,
                          timeout=120, env=cli_env())
    assert done.returncode == 0 and done.stdout.strip() == "interrupted after the row", (done.stdout, done.stderr)
    assert [r["seed"] for r in jsonl_is_whole_rows(path)] == [0]


# ---------- N32 and issue 26 item 8: where the episodes fly ----------

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_address_where_nothing_listens_is_one_line_at_once(tmp_path, capsys, no_flight):
    port = free_port()
    assert main(["bench", str(suite_file(tmp_path)), "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "out"),
                 "--no-progress", "--no-png"]) == 2
    assert f"--address 127.0.0.1:{port}: nothing answers there (Connection refused)" in one_line_error(capsys)
    assert not (tmp_path / "out" / "episodes.jsonl").exists()


def test_address_that_is_not_a_ray_head_gives_up_within_the_limit_quietly(tmp_path):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    port = listener.getsockname()[1]
    env = {**cli_env(), cluster.CONNECT_TIMEOUT_ENV: "3"}
    try:
        res = subprocess.run([sys.executable, "-m", "mononav_core.cli", "bench", str(suite_file(tmp_path)), "--address",
                              f"127.0.0.1:{port}", "--out", str(tmp_path / "out"), "--no-progress"],
                             capture_output=True, text=True, env=env, timeout=240)  # Ray alone retries for minutes
    finally:
        listener.close()
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert lines[-1] == (f"mononav: error: --address 127.0.0.1:{port}: no Ray cluster answered within 3 s (a port that "
                         f"is not a Ray head's?); set {cluster.CONNECT_TIMEOUT_ENV} for a slower network"), res.stderr
    assert "rpc_client" not in res.stderr and "gcs_client" not in res.stderr, res.stderr  # Ray's retries kept off


def test_where_the_episodes_fly(monkeypatch):
    env = {"RAY_ADDRESS": "10.0.0.5:6379"}
    joined = cluster.resolve(None, None, env)
    assert (joined.kind, joined.address, joined.flag) == ("cluster", "10.0.0.5:6379", "RAY_ADDRESS")
    assert "named by RAY_ADDRESS" in joined.describe()
    local = cluster.resolve(2, None, env)
    assert local.kind == "local" and local.notes == ("mononav: note: RAY_ADDRESS=10.0.0.5:6379 ignored: --workers 2 "
                                                     "starts a local Ray instance",)
    assert cluster.resolve(0, None, env).kind == "process"
    assert cluster.resolve(None, None, {}).kind == "local"  # a new instance, never a cluster found here
    assert cluster.resolve(None, "auto", env).address == "10.0.0.5:6379"
    with pytest.raises(ConfigError, match=r"--address 'head': expected auto, local or HOST:PORT"):
        cluster.resolve(None, "head", {})
    # auto: another program's ray.init instance is not joined; the last `ray start` is, loudly.
    monkeypatch.setattr(cluster, "_found_on_this_machine", lambda: (None, ["10.0.0.9:6379"]))
    with pytest.raises(ConfigError, match=r"--address auto: no Ray cluster started on this machine with `ray start`.*"
                                          r"10.0.0.9:6379.*not joined unasked"):
        cluster.resolve(None, "auto", {})
    monkeypatch.setattr(cluster, "_found_on_this_machine", lambda: ("10.0.0.7:6379", ["10.0.0.7:6379"]))
    monkeypatch.setattr(cluster, "_cluster_owner", lambda: os.getuid())
    found = cluster.resolve(None, "auto", {})
    assert found.address == "10.0.0.7:6379" and "warning: --address auto joins the Ray cluster at 10.0.0.7:6379" in found.notes[0]
    monkeypatch.setattr(cluster, "_cluster_owner", lambda: os.getuid() + 1)
    with pytest.raises(ConfigError, match=r"belongs to another user"):
        cluster.resolve(None, "auto", {})


@pytest.mark.slow
def test_ray_address_in_the_environment_is_joined_and_named(tmp_path, monkeypatch, capsys):
    from ray.cluster_utils import Cluster

    monkeypatch.setenv("RAY_memory_monitor_refresh_ms", "0")  # see ray_env()
    node = {"num_cpus": 1, "object_store_memory": 100 * 1024**2}
    head = Cluster(initialize_head=True, head_node_args={**node, "include_dashboard": False})
    address = head.address
    try:
        monkeypatch.setenv("RAY_ADDRESS", head.address)  # as `ray job submit` sets it
        suite = suite_file(tmp_path, set=["run.max_time_s=1", "run.warm_start_plans=1"])
        assert main(["bench", str(suite), "--out", str(tmp_path / "out"), "--no-progress", "--no-png"]) == 0, \
            capsys.readouterr().err
    finally:
        head.shutdown()
    err = capsys.readouterr().err
    assert f"on the Ray cluster at {address} (named by RAY_ADDRESS)" in err, err
    assert "ray: Ray cluster (named by RAY_ADDRESS) at " in err and ": 1 node, 1 CPUs" in err, err
    assert [r["node"] is not None for r in read_rows(tmp_path / "out" / "episodes.jsonl")] == [True]
