"""Configs and checks shared by the reliability suite (tests/test_reliability_*.py).

Tiny episodes: the simulator with a 64x48 pinhole camera and the toy third-party depth / map /
planner, or the dataset vehicle playing the small synthetic recording; a few simulated seconds.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from core_helpers import TOY_SITE

SMALL_PINHOLE = {"model": "pinhole", "width": 64, "height": 48, "fx": 40.0, "fy": 40.0, "cx": 31.5, "cy": 23.5}
TOYS = {"depth": {"type": "toy-truth"}, "map": {"type": "toy-points"}, "planner": {"type": "toy-straight"}}


def sim_config(faults=(), vehicle_faults=(), run=None, **sections) -> dict:
    data = {
        "seed": 1,
        "vehicle": {"type": "sim", "world": {"family": "straight-hallway"},
                    "camera": {"intrinsics": SMALL_PINHOLE, "render_scale": 1.0}, "faults": list(vehicle_faults)},
        **TOYS,
        "retarget": {"camera": SMALL_PINHOLE},
        "run": {"warm_start_plans": 1, "max_time_s": 5, **(run or {})},
        "output": {"dir": "runs"},
    }
    if faults:
        data["faults"] = list(faults)
    data.update(sections)
    return data


def dataset_config(faults=(), run=None, **sections) -> dict:
    from mononav_core.plugins import PluginRegistry

    params = PluginRegistry().load("vehicles", "dataset").combination_test_params()
    data = {
        "seed": 1,
        "vehicle": {"type": "dataset", **params},
        **TOYS,
        # warm start 0: the planner's plan() runs on every replan (the playback ignores commands);
        # a goal beyond the recording: the playback runs to its end (stopped, end_of_recording)
        "run": {"warm_start_plans": 0, "max_time_s": 5, "goal_m": [50.0, 0.0, 1.0], **(run or {})},
        "output": {"dir": "runs"},
    }
    if faults:
        data["faults"] = list(faults)
    data.update(sections)
    return data


CONFIGS = {"sim": sim_config, "dataset": dataset_config}


def write_config(folder: Path, data: dict, name: str = "cfg.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def fly(tmp_path: Path, registry, data: dict, name: str = "run"):
    """Run in this process; returns (summary, run folder)."""
    from mononav_core.config import load_config
    from mononav_core.runner import execute_run

    config = load_config(write_config(tmp_path, data), registry)
    out = tmp_path / name
    summary, _ = execute_run(config, registry, out, load_installed_hooks=False)
    return summary, out


# A short default-stack flight: the simulator's left turn, the oracle (so replaying it needs the
# recorded depth), an occupancy map, primitives; 1.2 simulated s, about 8 frames.
ORACLE_RUN = {
    "seed": 3,
    "vehicle": {"type": "sim", "world": {"family": "left-turn"},
                "camera": {"frame_rate_hz": 10.0, "latency_s": 0.0, "render_scale": 0.25}},
    "depth": {"type": "oracle", "noise": "none"},
    "map": {"type": "occupancy"},
    "planner": {"type": "primitives", "min_clearance_m": 0.3, "duration_s": 0.5},
    "run": {"warm_start_plans": 0, "max_time_s": 1.2},
    "output": {"plot": False},
}


def fly_oracle_run(out: Path, **output) -> dict:
    """Fly ORACLE_RUN (with ``output`` keys added, e.g. ``record_views=True``) into ``out``, in this
    process, the installed hooks left out; returns its summary."""
    from mononav_core.config import resolve_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    registry = PluginRegistry()
    data = {**ORACLE_RUN, "output": {**ORACLE_RUN["output"], **output}}
    config = resolve_config(data, registry, source="<sim>", config_dir=out.parent)
    summary, _ = execute_run(config, registry, out, load_installed_hooks=False)
    return summary


def cli_env(viewer: bool = False) -> dict:
    """The environment of a ``mononav`` subprocess: the toy plugins on the path and, unless
    ``viewer``, the Rerun viewer plugin disabled (it would only slow the runs that do not use it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TOY_SITE), env.get("PYTHONPATH")]))
    if viewer:
        env.pop("MONONAV_DISABLE_PLUGINS", None)
    else:
        env["MONONAV_DISABLE_PLUGINS"] = "rerun"
    return env


def start_cli(*args, cwd=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mononav_core.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=cli_env())


def wait_for(predicate, timeout_s: float = 60.0, proc: subprocess.Popen | None = None) -> None:
    """Poll until ``predicate()`` (test plumbing: the run folder is written row by row)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the run ended before the moment came (rc {proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.05)
    raise AssertionError("the moment never came")


def csv_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def check_safe_ending(out: Path, summary: dict | None = None, started: bool = True,
                      frame_in_flight: bool = False) -> dict:
    """The promised ending: hovering then landed, recorded in summary.json and steps.csv; every
    recorded file complete and loadable. Returns the saved summary.

    ``frame_in_flight``: the run was cancelled asynchronously (Ray's cancel raises inside running
    Python, not at the loop's safe points), so the recording may hold the one frame the camera
    delivered whose processing the cancel cut short; every processed frame is still recorded."""
    saved = json.loads((out / "summary.json").read_text())
    if summary is not None:
        assert saved["outcome"] == summary["outcome"] and saved["reason"] == summary["reason"]
    if started:
        assert saved["landing"] == {"hovered": True, "landed": True, "error": None}, saved["landing"]
    steps = csv_rows(out / "steps.csv")
    if started:
        assert [r["event"] for r in steps[-2:]] == ["hover", "land"], steps[-3:]
    header = (out / "steps.csv").read_text().splitlines()[0].split(",")
    assert all(len(r) == len(header) and None not in r for r in steps)
    frames = csv_rows(out / "frames.csv")
    assert len(frames) == saved["frames"]
    rec = out / "recording"
    if not frames:  # the run ended before its first frame was processed: nothing was recorded
        assert not list(rec.glob("crazyflie-rgb-images/*.jpg"))
    elif rec.exists():
        from mononav_core.datasets.mononav import read_mononav

        recording = read_mononav(rec)  # strict: every file present and well formed
        recorded, processed = [f.index for f in recording], sorted({int(r["frame"]) for r in frames})
        if frame_in_flight and len(recorded) == len(processed) + 1:
            recorded = recorded[:-1]  # the last delivered frame, cut short by the cancel
        assert recorded == processed, (recorded[-5:], processed[-5:])
        for f in recording:
            assert cv2.imread(str(f.image_path)) is not None
        for pose in (rec / "crazyflie-poses").glob("*.txt"):
            assert np.loadtxt(pose).shape == (4, 4)
    assert not list(out.rglob(".*.tmp*")), "temporary files left behind"
    return saved


# -- a full disk ---------------------------------------------------------------------------------

@contextlib.contextmanager
def small_tmpfs(path: Path, size: str, skip: bool = True):
    """A tmpfs of ``size`` (``"1m"``, ``"256k"``) mounted at ``path`` (made here) and unmounted after.
    Mounting needs root in a container that allows it: where it cannot, the test is skipped saying
    so, or with ``skip=False`` None is yielded (for a test that has another way to fill a disk)."""
    path.mkdir()
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                              capture_output=True, text=True, timeout=30)
        reason = (done.stderr.strip() or f"exit {done.returncode}") if done.returncode else None
    except (OSError, subprocess.TimeoutExpired) as e:
        reason = str(e)
    if reason is not None:
        if skip:
            pytest.skip(f"cannot mount a small tmpfs here ({reason}): the disk-full test needs it")
        yield None
        return
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=30)


def fill_leaving(folder: Path, leave_bytes: int) -> None:
    """Fill ``folder``'s file system with one file until ``leave_bytes`` are free."""
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize
    with open(folder / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave_bytes))


def fill_up(folder: Path) -> None:
    """Fill ``folder``'s file system to the last byte: whole pages, then ever smaller files."""
    n = 0
    for size in (65536, 4096, 512, 64, 1):
        while True:
            try:
                with open(folder / f"filler-{n}", "wb") as f:
                    f.write(b"\0" * size)
                n += 1
            except OSError:
                break
