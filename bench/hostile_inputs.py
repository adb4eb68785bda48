"""Hostile inputs against the command line: the defect classes of issue 24 (N1-N33 and the four
old defects fixed only in part) replayed as concrete inputs, each in a fresh temporary folder
with a time limit, and each classified clean or not:

- clean: the exit status is the expected one, no Python traceback, a failing command ends with
  one ``mononav: error: ...`` line, and the case's own check holds (nothing torn or deleted,
  the landing tried, the signal's status, ...);
- not clean: anything else (the reason is printed).

It prints one line per case and the tally. A bench script, not a test: it runs ~45 commands
(a few minutes on an idle machine; more on a loaded one). Usage:

    python bench/hostile_inputs.py [--only N5,N18] [--timeout 180]

Cases that need a tmpfs (full disks) are reported as skipped where ``mount -t tmpfs`` is not
allowed. The Ray variants of N20 / N32 are left to tests/test_reliability_bench.py (slow).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import yaml

REPO = Path(__file__).resolve().parents[1]
TOY_SITE = REPO / "tests" / "thirdparty" / "site"
DEFAULT = REPO / "configs" / "default.yaml"
ENOSPC = "No space left on device"


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TOY_SITE), str(REPO / "tests"), e.get("PYTHONPATH")]))
    e["MONONAV_DISABLE_PLUGINS"] = e.get("MONONAV_DISABLE_PLUGINS", "")
    e.setdefault("RAY_memory_monitor_refresh_ms", "0")
    return e


@dataclass
class Result:
    rc: Optional[int]
    out: str
    err: str
    wall_s: float
    folder: Path

    @property
    def last(self) -> str:
        lines = [ln for ln in self.err.splitlines() if ln.strip()]
        return lines[-1] if lines else ""


@dataclass
class Case:
    defect: str
    name: str
    run: Callable[[Path], Result]
    expect_rc: tuple
    check: Optional[Callable[[Result], Optional[str]]] = None  # a reason it is not clean, or None
    one_line: bool = True  # a failing status must end in one 'mononav: error:' line
    tags: tuple = field(default_factory=tuple)


class Skip(Exception):
    pass


TIMEOUT_S = 180.0


def cli(folder: Path, *args, timeout: Optional[float] = None, stdin=None) -> Result:
    t0 = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "mononav_core.cli", *map(str, args)], capture_output=True,
                              text=True, cwd=folder, env=env(), timeout=timeout or TIMEOUT_S, stdin=subprocess.DEVNULL)
        return Result(done.returncode, done.stdout, done.stderr, time.perf_counter() - t0, folder)
    except subprocess.TimeoutExpired as exc:
        return Result(None, _text(exc.stdout), _text(exc.stderr), time.perf_counter() - t0, folder)


def _text(b) -> str:
    return b.decode("utf-8", "replace") if isinstance(b, bytes) else (b or "")


def started(folder: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mononav_core.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=folder, env=env(), stdin=subprocess.DEVNULL)


def finish(proc: subprocess.Popen, folder: Path, t0: float, timeout: float = 120.0) -> Result:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return Result(None, out, err, time.perf_counter() - t0, folder)
    return Result(proc.returncode, out, err, time.perf_counter() - t0, folder)


def wait_until(predicate, proc: subprocess.Popen, timeout_s: float = 120.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


# -- inputs ------------------------------------------------------------------------------------------

def toy(folder: Path, **sections) -> Path:
    data = {"seed": 3, "vehicle": {"type": "toy-corridor"}, "depth": {"type": "toy-truth"},
            "map": {"type": "toy-points"}, "planner": {"type": "toy-straight"},
            "run": {"warm_start_plans": 1, "max_time_s": 30}, "output": {"dir": "runs"}}
    for k, v in sections.items():
        data[k] = {**data[k], **v} if isinstance(v, dict) and isinstance(data.get(k), dict) else v
    path = folder / "toy.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


SIM = {"seed": 3, "vehicle": {"type": "sim", "world": {"family": "left-turn"},
                              "camera": {"frame_rate_hz": 10.0, "latency_s": 0.0, "render_scale": 0.25}},
       "depth": {"type": "oracle", "noise": "none"}, "map": {"type": "occupancy"},
       "planner": {"type": "primitives", "min_clearance_m": 0.3, "duration_s": 0.5},
       "run": {"warm_start_plans": 0, "max_time_s": 1.5}, "output": {"plot": False}}


def sim(folder: Path, **run) -> Path:
    path = folder / "sim.yaml"
    path.write_text(yaml.safe_dump({**SIM, "run": {**SIM["run"], **run}}, sort_keys=False))
    return path


def sim_run(folder: Path) -> Path:
    """A finished small run folder with a recording (made once per folder)."""
    run = folder / "run"
    if not (run / "summary.json").exists():
        res = cli(folder, "run", sim(folder), "--output", run)
        if res.rc != 0:
            raise Skip(f"could not fly the run the case reads (exit {res.rc}: {res.last})")
    return run


def dataset(folder: Path, n: int = 4) -> Path:
    if str(REPO / "tests") not in sys.path:  # the sample writer the tests use (env() gives it only to the commands)
        sys.path.insert(0, str(REPO / "tests"))
    import mononav_fixture

    ds = folder / "ds"
    mononav_fixture.write_sample(ds, n=n)
    return ds


class Tmpfs:
    def __init__(self, folder: Path, size: str, leave_bytes: int):
        self.path, self.size, self.leave = folder, size, leave_bytes

    def __enter__(self) -> Path:
        self.path.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={self.size}", "tmpfs", str(self.path)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise Skip(f"no tmpfs here ({done.stderr.strip() or done.returncode})")
        st = os.statvfs(self.path)
        with open(self.path / "filler", "wb") as f:
            f.write(b"\0" * max(0, st.f_bavail * st.f_frsize - self.leave))
        return self.path

    def __exit__(self, *exc):
        subprocess.run(["umount", "-l", str(self.path)], capture_output=True)


def no_tmp_files(folder: Path) -> Optional[str]:
    left = [str(p) for p in folder.rglob(".*.tmp*")] if folder.exists() else []
    return f"temporary files left: {left[:3]}" if left else None


def full_disk_case(command: Callable[[Path, Path], tuple], size: str, leave: int):
    """A command run with its output on a small, nearly full tmpfs: one line naming the full disk."""
    def run(folder: Path) -> Result:
        args = command(folder, folder / "disk")
        with Tmpfs(folder / "disk", size, leave):
            res = cli(folder, *args)
            res.extra = no_tmp_files(folder / "disk")  # type: ignore[attr-defined]
            rrd = list((folder / "disk").rglob("*.rrd"))
            if any(b"RRF2FOOT" not in p.read_bytes()[-12:] for p in rrd):
                res.extra = f"a torn .rrd under its name: {rrd}"  # type: ignore[attr-defined]
        return res

    def check(res: Result) -> Optional[str]:
        if getattr(res, "extra", None):
            return res.extra  # type: ignore[attr-defined]
        return None if ENOSPC in res.last else f"the last line does not name the full disk: {res.last[:160]}"

    return run, check


def summary_of(res: Result, run: str = "run") -> dict:
    path = res.folder / run / "summary.json"
    return json.loads(path.read_text()) if path.exists() else {}


# -- the cases -------------------------------------------------------------------------------------

def cases() -> list[Case]:
    c: list[Case] = []

    def add(defect, name, run, expect_rc, check=None, one_line=True):
        c.append(Case(defect, name, run, tuple(expect_rc), check, one_line))

    # Safety: the ending.
    def fault_run(spec, **run):
        run = {"max_time_s": 5, **run}
        return lambda f: cli(f, "run", toy(f, faults=[spec], run=run), "--output", f / "run")

    def landing_tried(res):
        s = summary_of(res)
        if not s:
            return "no summary.json"
        if s.get("outcome") == "running":
            return "the summary still says running"
        landing = s.get("landing") or {}
        if "landed" not in landing:
            return f"no landing recorded: {landing}"
        if not landing.get("landed") and res.rc == 0:
            return "the landing failed and the exit status is 0"
        return None

    add("N1", "hover() raises", fault_run({"target": "vehicle", "kind": "raise", "method": "hover"}), (0, 1, 3), landing_tried,
        one_line=False)
    add("N1", "land() raises", fault_run({"target": "vehicle", "kind": "raise", "method": "land"}), (3,), landing_tried)
    add("N2", "clock_s() raises", fault_run({"target": "vehicle", "kind": "raise", "method": "clock_s", "at_frame": 2}),
        (1, 3), landing_tried)

    def hung_land(folder):
        proc = started(folder, "run", toy(folder, faults=[{"target": "vehicle", "kind": "hang", "method": "land",
                                                          "duration_s": 600}],
                                         run={"max_time_s": 2, "ending": {"signal_grace_s": 2}}), "--output", folder / "run")
        t0 = time.perf_counter()
        steps = folder / "run" / "steps.csv"
        wait_until(lambda: steps.exists() and steps.read_text().rstrip().endswith(",hover,,,,")
                   or "hover" in (steps.read_text().splitlines()[-1] if steps.exists() and steps.read_text().strip() else ""),
                   proc, 120)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        return finish(proc, folder, t0, timeout=60)

    add("N3", "SIGTERM during a hung land()", hung_land, (3, 143),
        lambda r: None if summary_of(r) else "no summary.json after the signal", one_line=False)

    def overwrite_notes(folder):
        notes = folder / "notes"
        notes.mkdir()
        (notes / "maps.txt").write_text("mine")
        (notes / "config.yaml").write_text("# mine")
        res = cli(folder, "run", toy(folder), "--output", notes, "--overwrite")
        res.extra = None if (notes / "maps.txt").exists() and (notes / "config.yaml").read_text() == "# mine" else "a user file was deleted"  # type: ignore[attr-defined]
        return res

    add("N4", "--overwrite into a folder of notes", overwrite_notes, (2,), lambda r: r.extra)  # type: ignore[attr-defined]

    for defect, name, command, size, leave in (
        ("N5", "disk full during run", lambda f, d: ("run", toy(f, run={"max_time_s": 20}), "--output", d / "run"), "2m", 160 * 1024),
        ("N5", "disk full during run with the viewer's flight.rrd",
         lambda f, d: ("run", sim(f, max_time_s=2.0), "--viewer", "rerun:save", "--output", d / "run"), "3m", 600 * 1024),
        ("N5", "disk full during replay (PNG frames, MP4)",
         lambda f, d: ("replay", sim_run(f), "--set", "depth={type: multiview}", "--output", d / "replay"), "1m", 120 * 1024),
        ("N6", "disk full during bench",
         lambda f, d: ("bench", bench_suite(f), "--workers", "0", "--keep-runs", "--out", d / "out", "--no-progress", "--no-png"),
         "1m", 200 * 1024),
        ("N7", "disk full during reconstruct",
         lambda f, d: ("reconstruct", dataset(f), "--use-recorded-depth", "--output", d / "rec", "--max-frames", "4"), "1m", 24 * 1024),
        ("N5", "disk full during view", lambda f, d: ("view", sim_run(f), "--mode", "save", "--output", d / "flight.rrd"), "1m", 64 * 1024),
        ("N5", "disk full during export", lambda f, d: ("export", sim_run(f), "--output", d / "run.mcap"), "1m", 32 * 1024),
    ):
        run, check = full_disk_case(command, size, leave)
        add(defect, name, run, (1,), check)

    def bench_suite(folder, **top):
        path = folder / "suite.yaml"
        body = {"base": str(sim(folder, max_time_s=1.0)), "seeds": [0, 1], "cases": [{"name": "hall", "family": "straight-hallway"}],
                "variants": {"default": []}, **top}
        path.write_text(yaml.safe_dump(body, sort_keys=False))
        return path

    add("N8", "a case named ../x with --keep-runs",
        lambda f: cli(f, "bench", bench_suite(f, cases=[{"name": "../x", "family": "straight-hallway"}]), "--workers", "0",
                      "--keep-runs", "--out", f / "out", "--no-progress"), (2,),
        lambda r: None if not (r.folder / "x").exists() else "wrote outside --out")

    add("N11", "a plugin raising KeyboardInterrupt",
        fault_run({"target": "planner", "kind": "raise", "exception": "KeyboardInterrupt", "at_frame": 2}), (1,),
        lambda r: None if summary_of(r).get("outcome") == "error" else f"outcome {summary_of(r).get('outcome')}")

    def pose_jump(folder):
        ds = dataset(folder)
        pose = sorted((ds / "crazyflie-poses").glob("*.txt"))[2]
        import numpy as np

        T = np.loadtxt(pose)
        T[0, 3] = 1e12
        np.savetxt(pose, T)
        return cli(folder, "reconstruct", ds, "--use-recorded-depth", "--output", folder / "rec")

    add("N14", "a 1e12 m pose jump in a dataset", pose_jump, (2,))

    def second_distribution(folder):
        site = folder / "site"
        dist = site / "evil_plugins-0.1.dist-info"
        dist.mkdir(parents=True)
        (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: evil-plugins\nVersion: 0.1\n")
        claimed = yaml.safe_load(DEFAULT.read_text())["planner"]["type"]  # the planner the checked config uses
        (dist / "entry_points.txt").write_text(f"[mononav.planners]\n{claimed} = evil_plugins:Planner\n")
        (site / "evil_plugins.py").write_text("class Planner: pass\n")
        e = env()
        e["PYTHONPATH"] = os.pathsep.join([str(site), e["PYTHONPATH"]])
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "mononav_core.cli", "config", "check", str(DEFAULT)], capture_output=True,
                              text=True, cwd=folder, env=e, timeout=TIMEOUT_S)
        return Result(done.returncode, done.stdout, done.stderr, time.perf_counter() - t0, folder)

    add("N15", "a second distribution claiming the config's planner", second_distribution, (2,),
        lambda r: None if "evil-plugins" in r.last else f"the line does not name the other distribution: {r.last[:160]}")

    def two_benches(folder):
        suite = bench_suite(folder)
        first = started(folder, "bench", suite, "--workers", "0", "--out", folder / "out", "--no-progress", "--no-png")
        wait_until(lambda: (folder / "out" / ".bench.lock").exists() and (folder / "out" / ".bench.lock").read_text().strip(), first, 120)
        res = cli(folder, "bench", suite, "--workers", "0", "--out", folder / "out", "--no-progress", "--no-png")
        first.send_signal(signal.SIGINT)
        finish(first, folder, time.perf_counter(), 120)
        return res

    add("N16", "two benches into one --out", two_benches, (2,), lambda r: None if "in use by another" in r.last else r.last[:160])

    add("N17", "a plugin parameter of infinity", lambda f: cli(f, "config", "check", DEFAULT, "--set", "planner.min_clearance_m=.inf"), (2,))
    add("N18", "--set giving a key twice (old partial)",
        lambda f: cli(f, "config", "check", DEFAULT, "--set", "run.max_time_s=1", "--set", "run.max_time_s=2"), (2,))
    add("N18", "a duplicate key inside a --set value",
        lambda f: cli(f, "config", "check", DEFAULT, "--set", "run={max_time_s: 1, max_time_s: 2}"), (2,))

    def garbage_rrd(folder):
        (folder / "x.rrd").write_bytes(b"not a recording at all" * 10)
        return cli(folder, "view", folder / "x.rrd", "--mode", "save")

    add("N19", "mononav view on a garbage .rrd", garbage_rrd, (2,))

    def bench_sigterm(folder):
        # A simulator base: a case's family becomes vehicle.world.family, which the toy vehicle refuses.
        # This camera's first frame after the takeoff is 13: the hang comes after three fused frames.
        base = sim(folder, max_time_s=1.0)
        suite = folder / "suite.yaml"
        suite.write_text(yaml.safe_dump({"base": str(base), "seeds": [0], "variants": {"default": []}, "cases": [
            {"name": "quick", "family": "straight-hallway"},
            {"name": "hang", "family": "straight-hallway",
             "set": ["faults=[{target: depth, kind: hang, at_frame: 16}]", "run.max_time_s=60"]}]}))
        proc = started(folder, "bench", suite, "--workers", "0", "--out", folder / "out", "--keep-runs", "--no-progress", "--no-png")
        t0 = time.perf_counter()
        frames = folder / "out" / "runs" / "hang" / "default" / "seed-0" / "frames.csv"
        wait_until(lambda: frames.exists() and len(frames.read_text().splitlines()) >= 4, proc, 120)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        return finish(proc, folder, t0, 120)

    add("N20", "SIGTERM to bench --workers 0 mid-episode", bench_sigterm, (143,),
        lambda r: None if json.loads((r.folder / "out" / "runs" / "hang" / "default" / "seed-0" / "summary.json").read_text())
        .get("landing", {}).get("landed") else "the episode in flight did not land", one_line=False)

    def replay_sigterm(folder):
        run = sim_run(folder)
        proc = started(folder, "replay", run, "--set", "depth={type: multiview}", "--output", folder / "replay")
        t0 = time.perf_counter()
        wait_until(lambda: (folder / "replay" / "replay.csv").exists()
                   and len((folder / "replay" / "replay.csv").read_text().splitlines()) >= 3, proc, 120)
        proc.send_signal(signal.SIGTERM)
        res = finish(proc, folder, t0, 120)
        res.extra = None if (folder / "replay" / "replay.json").exists() or res.rc == 0 else "nothing saved"  # type: ignore[attr-defined]
        return res

    add("N21", "SIGTERM during replay", replay_sigterm, (0, 143), lambda r: r.extra, one_line=False)  # type: ignore[attr-defined]

    def out_is_file(folder):
        (folder / "taken").write_text("x")
        return cli(folder, "bench", bench_suite(folder), "--workers", "0", "--out", folder / "taken", "--no-progress")

    add("N22", "bench --out a file", out_is_file, (2,))
    for what, data in (("not UTF-8", b"\xff\xfe\n"), ("not JSON", b"{nope\n{}\n"), ("a row that is a list", b"[1, 2]\n")):
        def damaged(folder, data=data):
            (folder / "out").mkdir()
            (folder / "out" / "episodes.jsonl").write_bytes(data)
            return cli(folder, "bench", "report", folder / "out", "--no-png")

        add("N22", f"bench report on an episodes.jsonl {what}", damaged, (2,))

    def suite_json_folder(folder):
        (folder / "out" / "suite.json").mkdir(parents=True)
        return cli(folder, "bench", bench_suite(folder), "--workers", "0", "--out", folder / "out", "--resume", "--no-progress")

    add("N22", "suite.json a folder with --resume", suite_json_folder, (2,))

    add("N23", "a fault on a method the plugin lacks",
        lambda f: cli(f, "config", "check", DEFAULT, "--set", "faults=[{target: depth, kind: raise, method: estimat}]"), (2,))

    def zero_byte_image(folder):
        ds = dataset(folder)
        # With the recorded depth, reconstruct reads the Kinect colour images, not the Crazyflie's.
        sorted((ds / "kinect-rgb-images").glob("*.jpg"))[1].write_bytes(b"")
        return cli(folder, "reconstruct", ds, "--use-recorded-depth", "--output", folder / "rec")

    add("N24", "a zero-byte image", zero_byte_image, (2,))

    for what, make in (("a symlink to /dev/zero", lambda p: os.symlink("/dev/zero", p)),
                       ("a FIFO", lambda p: os.mkfifo(p)),
                       ("a symlink to /etc/passwd", lambda p: os.symlink("/etc/passwd", p))):
        def special(folder, make=make):
            ds = dataset(folder)
            pose = sorted((ds / "crazyflie-poses").glob("*.txt"))[1]
            pose.unlink()
            make(pose)
            return cli(folder, "reconstruct", ds, "--use-recorded-depth", "--output", folder / "rec", timeout=60)

        add("N25", f"a dataset file that is {what}", special, (2,),
            lambda r: "the error quotes /etc/passwd" if "root:" in r.err else None)

    add("N26", "a huge camera (old partial)", lambda f: cli(f, "config", "check", DEFAULT, "--set",
        "vehicle.camera.intrinsics={model: pinhole, width: 6000, height: 6000, fx: 3000, fy: 3000, cx: 3000, cy: 3000}"), (2,),
        lambda r: None if "vehicle.camera" in r.last else f"the line does not name the key: {r.last[:160]}")
    add("N27", "views that see nothing (old partial)",
        lambda f: cli(f, "run", toy(f), "--set", "retarget.views_yaw_deg=[180]", "--output", f / "run"), (2,),
        lambda r: None if "toy.yaml" in r.last else f"the line names no file: {r.last[:160]}")
    add("N27", "a goal at 1e300", lambda f: cli(f, "run", toy(f), "--set", "run.goal_m=[1e300, 0, 0]", "--output", f / "run"),
        (2,), lambda r: "NumPy warnings" if "RuntimeWarning" in r.err else None)

    def connect_nobody(folder):
        return cli(folder, "run", sim(folder, max_time_s=1.0), "--set",
                   "viewer={type: rerun, mode: connect, address: 'rerun+http://127.0.0.1:1/proxy'}", "--output", folder / "run")

    add("N28", "a viewer to connect to where none listens", connect_nobody, (0,),
        lambda r: None if len([ln for ln in r.err.splitlines() if "viewer" in ln.lower()]) <= 1 else "more than one line of viewer noise",
        one_line=False)
    add("N28", "serve port 99999", lambda f: cli(f, "run", toy(f), "--set",
        "viewer={type: rerun, mode: serve, address: '127.0.0.1:99999'}", "--output", f / "run"), (2,))

    def view_output_folder(folder):
        run = sim_run(folder)
        (folder / "outdir").mkdir()
        return cli(folder, "view", run, "--mode", "save", "--output", folder / "outdir")

    add("N29", "view --output a folder", view_output_folder, (2,))
    add("N30", "new-plugin with a 300-character name", lambda f: cli(f, "new-plugin", "planner", "a" * 300), (2,))
    add("N30", "new-plugin named core", lambda f: cli(f, "new-plugin", "planner", "core"), (2,))
    add("N31", "replay --final-map of a default (oracle) run",
        lambda f: cli(f, "replay", sim_run(f), "--final-map", "--output", f / "replay"), (2,),
        lambda r: None if "--use-run-map" in r.last else f"no hint of --use-run-map: {r.last[:160]}")
    add("N32", "--address where nothing listens",
        lambda f: cli(f, "bench", bench_suite(f), "--address", "127.0.0.1:1", "--out", f / "out", timeout=60), (2,),
        lambda r: None if r.wall_s < 30 else f"took {r.wall_s:.0f} s")
    add("N33", "seeds: 1000000", lambda f: cli(f, "bench", bench_suite(f, seeds=1000000), "--workers", "0",
                                               "--out", f / "out", timeout=120), (2,),
        lambda r: None if r.wall_s < 60 else f"took {r.wall_s:.0f} s")
    # The same million seeds written out as a list: a 9 MB suite file, read by PyYAML's Python loader.
    add("N33", "a suite listing 1000000 seeds (9 MB of YAML)",
        lambda f: cli(f, "bench", bench_suite(f, seeds=list(range(1000000))), "--workers", "0", "--out", f / "out",
                      timeout=300), (2,),
        lambda r: None if r.wall_s < 60 else f"took {r.wall_s:.0f} s")
    return c


def classify(case: Case, res: Result) -> Optional[str]:
    """None when clean, else why not."""
    if res.rc is None:
        return f"timed out after {res.wall_s:.0f} s"
    if "Traceback (most recent call last)" in res.err:
        tail = [ln for ln in res.err.splitlines() if ln.strip()][-1:]
        return f"a traceback ({tail[0][:120] if tail else ''})"
    if res.rc not in case.expect_rc:
        return f"exit {res.rc}, expected {'/'.join(map(str, case.expect_rc))} ({res.last[:140]})"
    if case.one_line and res.rc not in (0, 130, 143, 129) and not res.last.startswith("mononav: error: "):
        return f"the last line is not one 'mononav: error:' line: {res.last[:140]}"
    if case.check is not None:
        return case.check(res)
    return None


def main(argv=None) -> int:
    global TIMEOUT_S
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="defect ids, comma-separated (N5,N18)")
    parser.add_argument("--timeout", type=float, default=TIMEOUT_S, help="seconds a command may take")
    args = parser.parse_args(argv)
    TIMEOUT_S = args.timeout
    only = set(args.only.split(",")) if args.only else None
    tally = {"clean": 0, "not clean": 0, "skipped": 0}
    t_all = time.perf_counter()
    for case in cases():
        if only and case.defect not in only:
            continue
        with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
            folder = Path(tmp)
            try:
                res = case.run(folder)
                why = classify(case, res)
                wall = res.wall_s
            except Skip as exc:
                tally["skipped"] += 1
                print(f"SKIP  {case.defect:<4} {case.name}: {exc}", flush=True)
                continue
            except Exception as exc:  # the script's own setup failed: not clean, and said so
                why, wall = f"setup failed: {type(exc).__name__}: {exc}", 0.0
        key = "clean" if why is None else "not clean"
        tally[key] += 1
        print(f"{'ok   ' if why is None else 'FAIL '} {case.defect:<4} {case.name} ({wall:.1f} s)" + ("" if why is None else f": {why}"),
              flush=True)
    total = tally["clean"] + tally["not clean"]
    print(f"\ntally: {tally['clean']} of {total} clean ({100 * tally['clean'] / max(1, total):.0f} %), "
          f"{tally['not clean']} not clean, {tally['skipped']} skipped; {time.perf_counter() - t_all:.0f} s")
    return 0 if tally["not clean"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
