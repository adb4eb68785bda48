"""The ending that cannot be skipped (issue 24 item 2; N1, N2, N3, N10, N11, N21).

Every test here failed before the ending was rebuilt (mononav_core/episode/ending.py, signals.py):
a failing hover skipped land, a failing clock left the summary "running", a hung land or map save
held the process until SIGKILL, a plugin's KeyboardInterrupt read as the user's Ctrl-C, and a
hook failing at run end exited 0.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from core_helpers import write_toy_config
from mononav_core.config import load_config
from mononav_core.outcomes import EXIT_LANDING_FAILED, run_exit_status
from mononav_core.runner import execute_run
from mononav_core.signals import SignalGuard
from reliability_helpers import cli_env, csv_rows, wait_for

GOAL = {"goal_m": [11, 0, 0.5], "max_time_s": 60}


def fly(tmp_path, registry, faults=(), run=None, signals=None, name="run", **sections):
    data = dict(sections)
    if faults:
        data["faults"] = list(faults)
    config = load_config(write_toy_config(tmp_path, run={**GOAL, **(run or {})}, **data), registry)
    return execute_run(config, registry, tmp_path / name, signals=signals, load_installed_hooks=False)


def saved(folder):
    return json.loads((folder / "summary.json").read_text())


def vehicle_fault(method, kind="raise", **keys):
    return {"target": "vehicle", "kind": kind, "method": method, **keys}


# -- N1: hover raising skipped land; a failed landing exited 0 --------------------------------
def test_a_failing_hover_still_lands(tmp_path, registry):
    summary, run = fly(tmp_path, registry, [vehicle_fault("hover")])
    assert summary["outcome"] == "goal_reached", summary["reason"]
    assert summary["landing"]["hovered"] is False and summary["landing"]["landed"] is True
    assert summary["landing"]["error"].startswith("hover: InjectedFault: injected fault raise (vehicle.hover)")
    assert [c["call"] for c in summary["ending"]["calls"]] == ["hover", "land"]
    assert run.components.vehicle.landed
    assert csv_rows(tmp_path / "run" / "steps.csv")[-1]["event"] == "land"
    assert run_exit_status(summary) == (0, None)


def test_a_failing_land_is_a_failed_landing_with_its_own_exit_status(tmp_path, registry):
    summary, _ = fly(tmp_path, registry, [vehicle_fault("land")])
    assert summary["outcome"] == "error" and summary["reason"].startswith("landing failed: vehicle plugin 'toy-corridor'")
    assert "the vehicle may not have landed" in summary["reason"]
    assert summary["episode_outcome"]["outcome"] == "goal_reached"
    assert summary["failure"]["stage"] == "landing"
    assert summary["landing"] == {"hovered": True, "landed": False, "error": summary["landing"]["error"]}
    assert saved(tmp_path / "run")["outcome"] == "error"
    status, line = run_exit_status(summary)
    assert status == EXIT_LANDING_FAILED and line.startswith("mononav: error: landing failed")


def _motors_off_vehicle(registry):
    base = registry.load("vehicles", "toy-corridor")

    class WithMotorsOff(base):
        def motors_off(self):
            self.motors_were_cut = True

    registry.register("vehicles", "toy-motors-off", WithMotorsOff)


def test_a_hung_land_is_bounded_then_the_motors_are_cut(tmp_path, registry):
    _motors_off_vehicle(registry)
    summary, run = fly(tmp_path, registry, [vehicle_fault("land", "hang", duration_s=30)],
                       run={"ending": {"land_timeout_s": 0.3}}, vehicle={"type": "toy-motors-off"})
    calls = {c["call"]: c for c in summary["ending"]["calls"]}
    assert calls["land"]["ok"] is False and calls["land"]["error"] == "did not return within 0.3 s"
    assert calls["motors_off"]["ok"] is True and summary["ending"]["motors_off"] is True
    assert getattr(run.components.vehicle, "motors_were_cut", False)
    assert summary["outcome"] == "error" and summary["landing"]["landed"] is False


# -- N2: clock_s raising: no landing, a traceback, the summary stayed "running" -----------------
def test_a_failing_clock_still_lands_and_saves(tmp_path, registry):
    summary, run = fly(tmp_path, registry, [vehicle_fault("clock_s", at_frame=3)])
    assert summary["outcome"] == "error" and "vehicle plugin 'toy-corridor'" in summary["reason"]
    assert summary["landing"]["landed"] is True and run.components.vehicle.landed
    on_disk = saved(tmp_path / "run")
    assert on_disk["outcome"] == "error" and on_disk["flight_time_s"] is None
    assert any(c["call"].startswith("clock_s") and not c["ok"] for c in on_disk["ending"]["calls"])


# -- N11: a plugin raising KeyboardInterrupt was reported as the user's Ctrl-C -------------------
def test_a_plugins_keyboard_interrupt_is_its_failure_not_the_users_ctrl_c(tmp_path, registry):
    fault = {"target": "planner", "kind": "raise", "exception": "KeyboardInterrupt", "at_frame": 2}
    with SignalGuard() as guard:
        summary, run = fly(tmp_path, registry, [fault], signals=guard)
    assert summary["outcome"] == "error", summary["reason"]
    assert "planner plugin 'toy-straight' raised KeyboardInterrupt" in summary["reason"]
    assert "not a signal" in summary["reason"] and summary["failure"]["kind"] == "planner"
    assert run.components.vehicle.landed and run_exit_status(summary, guard.first_signal)[0] == 1


# -- N21: a hook failing at run end exited 0 silently -------------------------------------------
FAILING_END_HOOK = '''
from mononav_core.hooks import hookimpl

@hookimpl
def mononav_run_end(run, summary):
    raise RuntimeError("uploader down")
'''


def _site_with_hook(tmp_path, source, name="endhook"):
    site = tmp_path / "site"
    info = site / f"{name}-0.1.dist-info"
    info.mkdir(parents=True)
    (site / f"{name}.py").write_text(source)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[mononav.hooks]\n{name} = {name}\n")
    env = cli_env()
    env["PYTHONPATH"] = f"{site}:{env['PYTHONPATH']}"
    return env


def _cli(args, env, **kw):
    return subprocess.Popen([sys.executable, "-m", "mononav_core.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def test_a_hook_failing_at_run_end_exits_1_naming_it(tmp_path):
    env = _site_with_hook(tmp_path, FAILING_END_HOOK)
    config = write_toy_config(tmp_path, run=GOAL, output={"progress": False})
    proc = _cli(["run", config, "--output", tmp_path / "run"], env)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    lines = [line for line in err.splitlines() if line.startswith("mononav:")]
    assert lines == ["mononav: error: hook plugin 'endhook' in mononav_run_end failed: RuntimeError: uploader down"]
    on_disk = saved(tmp_path / "run")
    assert on_disk["outcome"] == "goal_reached" and on_disk["hook_errors"] and on_disk["landing"]["landed"]


# -- N3: a hung land() or map save deferred signals without a time limit ------------------------
def _start_toy(tmp_path, faults, run=None, name="run"):
    config = write_toy_config(tmp_path, run={**GOAL, "ending": {"signal_grace_s": 1.0, "land_timeout_s": 600},
                                              **(run or {})}, faults=faults, output={"progress": False})
    return _cli(["run", config, "--output", tmp_path / name], cli_env()), tmp_path / name


def test_a_signal_during_a_hung_land_escalates_after_the_grace_period(tmp_path):
    proc, out = _start_toy(tmp_path, [vehicle_fault("land", "hang", duration_s=3600)])
    wait_for(lambda: any(r["event"] == "hover" for r in csv_rows(out / "steps.csv")), 240, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)  # before: only SIGKILL ended it
    assert proc.returncode == EXIT_LANDING_FAILED, err
    on_disk = saved(out)
    land = [c for c in on_disk["ending"]["calls"] if c["call"] == "land"][0]
    assert land["error"] == "abandoned after SIGTERM and the 1 s grace period"
    assert on_disk["outcome"] == "error" and on_disk["episode_outcome"]["outcome"] == "goal_reached"
    assert "finishing that first (at most 1 s" in err


def test_a_signal_during_a_hung_map_save_still_writes_the_summary(tmp_path):
    proc, out = _start_toy(tmp_path, [{"target": "map", "kind": "hang", "method": "save", "duration_s": 3600}])
    wait_for(lambda: (out / "summary.json").exists() and '"running"' not in (out / "summary.json").read_text()[:200],
             240, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    on_disk = saved(out)
    assert on_disk["outcome"] == "goal_reached" and on_disk["landing"]["landed"]
    assert on_disk["artifact_errors"]["map"] == "abandoned after SIGTERM and the 1 s grace period"


# -- N10: pipelined depth with a hung worker ---------------------------------------------------
# Every estimate hangs, from the first frame: the worker is in the hung call whenever the run ends.
# (A hang from frame 5 was flaky under load: the loop's simulated clock outran the worker, which
# had not reached frame 5 when the blind-flight watch ended the run, so it did end: true, not a race.)
# Before its first fusion the loop waits for the worker at every step (the warm-start wait), so
# the worker has taken the first frame long before the watch fires.
HUNG_DEPTH = [{"target": "depth", "kind": "hang", "at_frame": 0, "duration_s": 3600}]


def test_a_hung_depth_worker_ends_a_run_with_its_own_status(tmp_path):
    run = {"pipelined_depth": "on", "frame_timeout_s": 0.5, "ending": {"call_timeout_s": 1.0}}
    proc, out = _start_toy(tmp_path, HUNG_DEPTH, run=run)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    on_disk = saved(out)
    worker = on_disk["pipelined_depth"]
    assert on_disk["stop_code"] == "blind_flight" and worker["fused"] == 0
    assert worker["worker_ended"] is False and isinstance(worker["worker_left_in_frame"], int), worker
    # SIGTERM while the worker hangs, the loop held in a hung apply (it can end no other way).
    hung_apply = vehicle_fault("apply", "hang", at_frame=1, duration_s=3600)
    proc, out = _start_toy(tmp_path, HUNG_DEPTH + [hung_apply], run=run, name="term")
    wait_for(lambda: len(csv_rows(out / "steps.csv")) >= 1, 240, proc)  # after a warm-start wait, so mid-run
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert saved(out)["outcome"] == "interrupted"


def test_a_worker_left_behind_is_reported_as_it_was_when_the_wait_gave_up():
    """``worker_ended`` / ``worker_left_in_frame`` are read when the bounded wait gives up, from
    the worker's own bookkeeping: a worker that ends later does not change them."""
    import threading
    from types import SimpleNamespace

    from mononav_core.pipelined_perception import DepthWorker
    from mononav_core.testing.maps import CAMERA
    from mononav_core.types import Frame, Observation, VehicleState

    entered, release = threading.Event(), threading.Event()

    def hung_estimate(observation):
        entered.set()
        release.wait(60)
        return SimpleNamespace(observation=observation)

    worker = DepthWorker(SimpleNamespace(estimate=hung_estimate), warm_wait_s=0.0)
    image = np.zeros((2, 2, 3), np.uint8)
    frame = Frame(image, CAMERA, 0.0, np.eye(4), index=7)
    observation = Observation(VehicleState(0.0, np.eye(4)), frame)
    worker.step(observation, 0.0, lambda: 0.0)
    assert entered.wait(60)  # the worker is in the call
    assert worker.close(0.05) is False
    release.set()
    assert worker._perception.close(60)  # it has ended now; the report keeps what held at the give-up
    report = worker.report()
    assert report["worker_ended"] is False and report["worker_left_in_frame"] == 7
    idle = DepthWorker(SimpleNamespace(estimate=hung_estimate), warm_wait_s=0.0)
    idle.step(observation, 0.0, lambda: 0.0)  # released: returns at once
    assert idle.close(60) is True and idle.report()["worker_left_in_frame"] is None


# -- the parts: bounded calls, the grace period --------------------------------------------------
def test_a_bounded_call_records_every_way_a_call_can_fail():
    from mononav_core.episode.ending import CallLog, bounded_call

    log = CallLog()

    def raises():
        raise OSError("radio gone")

    assert bounded_call(log, "ok", lambda: 7, 5.0) == (True, 7)
    assert bounded_call(log, "raises", raises, 5.0) == (False, None)
    assert bounded_call(log, "hangs", lambda: time.sleep(30), 0.2) == (False, None)
    assert bounded_call(log, "quiet", lambda: 1, 5.0, record_ok=False) == (True, 1)
    assert [(c["call"], c["ok"], c.get("error")) for c in log.calls] == [
        ("ok", True, None), ("raises", False, "OSError: radio gone"), ("hangs", False, "did not return within 0.2 s")]


DEFERRED_SIGNAL = """
import os, signal, time
from mononav_core.signals import EndingEscalated, SignalGuard

def expect_escalation(guard):
    try:
        with guard.abandonable():
            time.sleep(30)  # a hung call: abandoned once the grace period is over
    except EndingEscalated as escalation:
        return escalation
    raise AssertionError("the hung call was not abandoned")

with SignalGuard(grace_s=0.2) as guard:
    with guard.shielded():
        os.kill(os.getpid(), signal.SIGTERM)  # deferred: nothing is raised here
        first = expect_escalation(guard)
        assert first.signal_name == "SIGTERM" and first.grace_s == 0.2, vars(first)
        with guard.critical():
            time.sleep(0.6)  # never abandoned (the next grace period runs out meanwhile)
        expect_escalation(guard)  # ... so the next abandonable call is abandoned at once
assert guard.received == ["SIGTERM"] and guard.escalations == 2, (guard.received, guard.escalations)
print("escalated twice")
"""


def test_a_deferred_signal_abandons_only_abandonable_calls_after_the_grace_period():
    """In a child process: the guard installs its own SIGTERM handler and the test signals itself,
    which can end a test runner's worker process (a pytest-xdist worker crashed on it in CI)."""
    done = subprocess.run([sys.executable, "-c", DEFERRED_SIGNAL], capture_output=True, text=True, timeout=120,
                          env=cli_env())
    assert done.returncode == 0 and done.stdout.strip() == "escalated twice", (done.returncode, done.stdout, done.stderr)


# -- N21 (second part): replay on SIGTERM died by the signal (rc -15) without saving ------------
def test_replay_on_sigterm_saves_what_was_replayed(tmp_path):
    from mononav_core.plugins import PluginRegistry

    dataset = PluginRegistry().load("vehicles", "dataset").combination_test_params()["path"]
    out = tmp_path / "replay"
    hang = "faults=[{target: planner, kind: hang, at_frame: 4, duration_s: 3600}]"
    proc = _cli(["replay", dataset, "--use-recorded-depth", "--no-draw", "--output", out, "--set", hang], cli_env())
    wait_for(lambda: len(csv_rows(out / "replay.csv")) >= 2, 240, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert f"mononav: replay interrupted by SIGTERM; what was replayed is saved in {out}" in err
    report = json.loads((out / "replay.json").read_text())
    assert report["interrupted"] == "SIGTERM" and report["steps"] == len(csv_rows(out / "replay.csv")) >= 2
    assert (out / "config.yaml").exists()
