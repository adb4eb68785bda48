"""What a run tells you (issue 26 item 6): ``--log-level info`` tells the story of a run, one line
per event (plans as their choice changes, stops, recoveries, collision-monitor interventions,
watchdogs, the files written); off a terminal a run prints its progress line as plain text; the
default level prints none of the story.

The dead end: the toy corridor's end wall 4 m ahead, the goal behind it, two recoveries; the
lines are compared with what the run itself recorded (summary.json, steps.csv).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest

from core_helpers import REPO, TOY_SITE, write_toy_config
from mononav_core.cli import _configure_logging, main

DEAD_END = {
    "vehicle": {"type": "toy-corridor", "end_x_m": 4.0},
    # The constant slowdown: the toy meets the end wall at 0.75 of its speed and the monitor stops
    # it, a stop the story must tell (the default approach profile slows it to the planner's stop).
    "run": {"goal_m": [10.0, 0.0, 0.5], "max_time_s": 30, "warm_start_plans": 1,
            "collision_monitor": {"slowdown_profile": "constant"}},
    "recoveries": [{"type": "yaw-scan"}, {"type": "back-off"}],
    "output": {"progress": "off"},
}


PLANNER_STOP = re.compile(r"t=\S+ s planner stop \[")


@pytest.fixture
def quiet_afterwards():
    yield
    _configure_logging("warning")  # main() left the CLI's handler at the level of the test


def _story(err: str) -> list[str]:
    return [line.removeprefix("mononav: info: ") for line in err.splitlines() if line.startswith("mononav: info: ")]


def _spells(zones: list[str], zone: str) -> int:
    """Runs of consecutive steps in ``zone`` (a monitor stop, or any other zone, ends a run)."""
    return sum(1 for i, z in enumerate(zones) if z == zone and (i == 0 or zones[i - 1] != zone))


@pytest.fixture(scope="module")
def dead_end(tmp_path_factory):
    """(stderr, summary, steps rows, run folder) of the dead end flown at --log-level info."""
    tmp = tmp_path_factory.mktemp("dead-end")
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(TOY_SITE))
    err = io.StringIO()
    mp.setattr(sys, "stderr", err)
    out = tmp / "run"
    try:
        status = main(["--log-level", "info", "run", str(write_toy_config(tmp, **DEAD_END)), "--output", str(out)])
    finally:
        mp.undo()
        _configure_logging("warning")
        for name in [m for m in sys.modules if m == "mononav_toy" or m.startswith("mononav_toy.")]:
            del sys.modules[name]
    assert status == 0, err.getvalue()
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader(open(out / "steps.csv")))
    return err.getvalue(), summary, rows, out


def test_the_dead_end_tells_each_recovery_and_the_stop(dead_end):
    err, summary, rows, out = dead_end
    story = _story(err)
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "recoveries_exhausted", summary["reason"]
    flown = [e["recovery"] for e in summary["recovery_log"] if "rejected" not in e]
    assert sum(summary["recoveries"].values()) == len(flown) >= 2, summary["recoveries"]
    told = [m.group(1) for line in story if (m := re.search(r"s recovery (\S+) \(attempt \d+", line))]
    assert told == flown, story
    refused = [e for e in summary["recovery_log"] if "rejected" in e]
    assert sum(" refused: " in line for line in story) == len(refused)
    # Each stop that went to the recoveries is told once, a planner's or the monitor's ("then the
    # recoveries"); the recoveries answered all but the last, which ends the episode.
    answered = [m.group(1) for line in story if (m := re.search(r" after the (planner|monitor) stop \[", line))]
    assert len(answered) == len(flown) + 1, story
    stops = [line for line in story if PLANNER_STOP.match(line)]
    assert len(stops) == answered.count("planner") and all("obstacle ahead" in line for line in stops), story
    handed = [line for line in story if "collision monitor stop (" in line and line.endswith("then the recoveries")]
    assert len(handed) == answered.count("monitor"), story
    assert sum("no recovery helps" in line for line in story) == 1
    ended = [line for line in story if line.startswith("episode ended: ")]
    assert ended == [f"episode ended: stopped [recoveries_exhausted]: {summary['reason']} "
                     f"({summary['replans']} plans, {summary['steps']} setpoints flown)"]


def test_the_dead_end_tells_each_monitor_intervention(dead_end):
    err, summary, rows, out = dead_end
    story = _story(err)
    report = summary["collision_monitor"]
    zones = [r["monitor_zone"] for r in rows]
    assert report["stops"] >= 1 and report["slowdowns"] >= 1, report
    assert sum("collision monitor stop (" in line for line in story) == report["stops"] == zones.count("stop")
    # A slowdown is told when it begins (each slowed setpoint is a debug line).
    assert sum("collision monitor: slowing to " in line for line in story) == _spells(zones, "slowdown")
    assert _spells(zones, "slowdown") < report["slowdowns"]


def test_plans_are_told_when_their_choice_changes_not_at_every_replan(dead_end):
    err, summary, rows, out = dead_end
    story = _story(err)
    plans = [line for line in story if re.search(r"s plan \d+: ", line)]
    stops = sum(PLANNER_STOP.match(line) is not None for line in story)
    assert plans and plans[0].startswith("t=0.00 s plan 1: a plan, 1.00 s, goal 10.00 m away")
    # The toy planner always flies the same straight plan: told first, then again only after a
    # recovery or a monitor stop (the choice it held is forgotten there).
    resets = sum(summary["recoveries"].values()) + summary["collision_monitor"]["stops"]
    assert 2 <= len(plans) <= 1 + resets < summary["replans"] - stops, plans


def test_the_files_written_are_told(dead_end):
    err, summary, rows, out = dead_end
    story = _story(err)
    assert f"wrote {out / 'summary.json'} (outcome stopped)" in story
    assert any(line.startswith("wrote the map: map") for line in story), story
    assert f"wrote {out / 'top_down.png'}" in story
    assert any(line.startswith("wrote config.yaml (") and "steps.csv (" in line for line in story)
    assert any(line.startswith(f"wrote recording/: {summary['frames']} frames (") for line in story), story
    assert (out / "map.ply").is_file() and (out / "top_down.png").is_file()


def test_the_default_level_tells_none_of_it(tmp_path, toy_site, capsys, quiet_afterwards):
    cfg = write_toy_config(tmp_path, **DEAD_END)
    assert main(["run", str(cfg), "--output", str(tmp_path / "run")]) == 0
    captured = capsys.readouterr()
    assert "mononav: info:" not in captured.err and "mononav: debug:" not in captured.err, captured.err
    assert "outcome=stopped" in captured.out


def test_debug_adds_every_plan_and_each_slowed_setpoint(tmp_path, toy_site, capsys, quiet_afterwards):
    cfg = write_toy_config(tmp_path, **{**DEAD_END, "run": {**DEAD_END["run"], "max_time_s": 6}})
    assert main(["--log-level", "debug", "run", str(cfg), "--output", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    debug_plans = [line for line in err.splitlines() if re.match(r"mononav: debug: t=\S+ s plan \d+: ", line)]
    stops = [line for line in _story(err) if PLANNER_STOP.match(line)]
    assert len(debug_plans) + len(stops) == summary["replans"] and len(debug_plans) > 1, debug_plans[:3]
    slowed = [line for line in err.splitlines() if "collision monitor: slowing to " in line]
    assert len(slowed) == summary["collision_monitor"]["slowdowns"]


# -- watchdogs -------------------------------------------------------------------------------------
def _fly(tmp_path, registry, caplog, **sections):
    from mononav_core.config import load_config
    from mononav_core.runner import execute_run

    caplog.set_level(logging.INFO, logger="mononav_core")
    config = load_config(write_toy_config(tmp_path, **sections), registry)
    summary, _ = execute_run(config, registry, None, load_installed_hooks=False)
    return summary, [r.getMessage() for r in caplog.records if r.name.startswith("mononav_core") and r.levelno == logging.INFO]


def test_blind_flight_and_dropped_readings_are_told(tmp_path, registry, caplog):
    from test_depth_envelope import AbsurdDepth

    registry.register("depth", "absurd", AbsurdDepth)
    summary, story = _fly(tmp_path, registry, caplog, depth={"type": "absurd"}, run={"blind_frames_max": 3})
    assert summary["stop_code"] == "blind_flight"
    watch = [line for line in story if " watchdog blind flight: " in line]
    assert len(watch) == 1 and summary["reason"] in watch[0] and watch[0].endswith("; ending the flight")
    dropped = [line for line in story if " depth out of range: " in line]
    assert len(dropped) == 1 and "frame 0" in dropped[0], story  # the first frame at info, the rest at debug
    assert summary["depth_quality"]["out_of_range_pixels"] > 0


def _jumping(registry, frozen: bool):
    from mononav_core.types import VehicleState

    base = registry.load("vehicles", "toy-corridor")

    class Faulty(base):
        def _state(self, truth=False):
            state = super()._state(truth)
            if truth or self._t < 1.0:
                return state
            if frozen:  # the estimate stops at t = 1 s while the vehicle flies on
                self._held = getattr(self, "_held", None) or state
                return self._held
            T = state.T_world_body.copy()
            T[1, 3] += 3.0
            return VehicleState(state.time_s, T)

    return Faulty


@pytest.mark.parametrize("fault, code", [("jump", "pose_jump"), ("frozen", "frozen_odometry")])
def test_the_estimate_watchdogs_are_told(tmp_path, registry, caplog, fault, code):
    registry.register("vehicles", "faulty", _jumping(registry, fault == "frozen"))
    summary, story = _fly(tmp_path, registry, caplog, vehicle={"type": "faulty"},
                          run={"max_time_s": 8, "collision_monitor": {"enabled": False}})
    assert summary["stop_code"] == code, summary["reason"]
    watch = [line for line in story if f" watchdog {code.replace('_', ' ')}: " in line]
    assert len(watch) == 1 and summary["reason"] in watch[0], story


# -- off a terminal --------------------------------------------------------------------------------
def test_off_a_terminal_a_run_prints_plain_progress_lines(tmp_path):
    import os

    cfg = write_toy_config(tmp_path, **{**DEAD_END, "output": {"progress": "auto"}})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(TOY_SITE), os.environ.get("PYTHONPATH")])))
    done = subprocess.run([sys.executable, "-m", "mononav_core.cli", "run", str(cfg), "--output", str(tmp_path / "run")],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                          env=env, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr and "mononav: info:" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if re.match(r"t=\s*\d+\.\d\ds frames=\s*\d+ replans=", line)]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert lines[0].startswith("t=  0.00s frames=   1 replans=   1 ") and lines[-1].endswith("ended: stopped"), lines
    # Each event has its line: the planner stops, the recoveries, the monitor stops; each recovery
    # right after the stop it answers.
    recoveries = [i for i, line in enumerate(lines) if re.search(r" recovery \S+$", line)]
    assert len(recoveries) == sum(summary["recoveries"].values()) >= 1, lines
    assert all(re.search(r" (planner stop|collision monitor stop): ", lines[i - 1]) for i in recoveries), lines
    assert sum(" planner stop: " in line for line in lines) >= 1
    assert sum(" collision monitor stop: " in line for line in lines) == summary["collision_monitor"]["stops"]


def test_progress_lines_come_every_period_between_events():
    from types import SimpleNamespace

    import numpy as np

    from mononav_core.progress import ProgressLines, progress_mode
    from mononav_core.testing.planners import state_at
    from mononav_core.types import Plan, Setpoint, StepEvents

    now = [0.0]
    stream = io.StringIO()
    lines = ProgressLines(stream, period_s=5.0, clock=lambda: now[0])
    run = SimpleNamespace(goal_world_m=np.array([3.0, 4.0, 0.4]), pipeline=SimpleNamespace(frames=12), replans=3,
                          recovery=SimpleNamespace(log=[]))
    plan = Plan((Setpoint(0.5, 0.0, 0.0, 0.4, 0.1),), np.zeros((2, 3)))
    record = SimpleNamespace(state=state_at(), monitor=None, phase="flight", events=StepEvents())
    lines.mononav_plan_computed(run=run, state=state_at(), result=plan)  # the first plan: a line
    for t in (1.0, 2.0, 4.9):  # steps within the period: none
        now[0] = t
        lines.mononav_step(run=run, record=record)
    now[0] = 5.0
    lines.mononav_step(run=run, record=record)  # the period is over: a line
    lines.mononav_run_end(run=run, summary={"outcome": "goal_reached"})
    text = stream.getvalue().splitlines()
    assert len(text) == 3 and all("frames=  12 replans=   3" in t for t in text), text
    assert text[-1].endswith("[plan] ended: goal_reached")
    assert progress_mode("off") == "off" and progress_mode("on", io.StringIO()) == "bar"
    assert progress_mode("auto", io.StringIO()) == "lines"  # not a terminal


# -- mononav view writes outside the run folder it reads -------------------------------------------
def _read_only_run(folder: Path) -> Path:
    """A minimal run folder (config.yaml + steps.csv, no flight.rrd), without write bits."""
    import os

    folder.mkdir(parents=True)
    (folder / "config.yaml").write_text("seed: 0\n")
    (folder / "steps.csv").write_text("step,time_s,x_m,y_m,z_m,yaw_rad\n0,0.0,0,0,1,0\n1,0.5,0.2,0,1,0\n")
    for p in folder.iterdir():
        os.chmod(p, 0o444)
    os.chmod(folder, 0o555)
    return folder


@pytest.fixture
def read_only_run(tmp_path, monkeypatch):
    import os

    pytest.importorskip("rerun", reason="the rerun viewer is not installed")
    run = _read_only_run(tmp_path / "inputs" / "run")
    monkeypatch.chdir(tmp_path)
    yield run
    os.chmod(run, 0o755)


def test_view_builds_its_recording_in_a_new_runs_folder(read_only_run, tmp_path, capsys):
    from test_inputs_read_only import snapshot

    before = snapshot(read_only_run)
    assert main(["view", str(read_only_run), "--mode", "save"]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    made = sorted((tmp_path / "runs").glob("*-view-run/flight.rrd"))
    assert len(made) == 1 and out.startswith(f"{made[0]}: "), out  # says where
    assert snapshot(read_only_run) == before and not (read_only_run / "flight.rrd").exists()
    # --rebuild builds a new one too, beside the first, and leaves the run folder as it was.
    assert main(["view", str(read_only_run), "--mode", "save", "--rebuild"]) == 0
    assert len(sorted((tmp_path / "runs").glob("*-view-run*/flight.rrd"))) == 2
    assert snapshot(read_only_run) == before


def test_view_refuses_an_output_inside_the_run_folder(read_only_run, capsys):
    from test_inputs_read_only import snapshot

    before = snapshot(read_only_run)
    for target in (read_only_run / "flight.rrd", read_only_run / "sub" / "x.rrd"):
        assert main(["view", str(read_only_run), "--mode", "save", "--output", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "lies inside the input" in err[0] and "read-only" in err[0], err
    assert snapshot(read_only_run) == before
