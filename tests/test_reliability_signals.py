"""The reliability suite, subprocess part (issue 14 item 3): ``mononav run``'s exit status and
its ending under signals at several moments (import, warm start, mid-flight, saving), a plugin
fault's exit status, and concurrent runs of one config.

Moments are made deterministic with injected ``hang`` faults: the run waits inside a plugin
while the test watches the run folder (rows reach the disk as they are written) and signals."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from reliability_helpers import (check_safe_ending, csv_rows, dataset_config, fill_up, sim_config, small_tmpfs, start_cli,
                                 wait_for, write_config)

STATUS = {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}
FIRST_FRAME = 4  # the simulator's first processed frame (earlier ones go by during the takeoff)


def finish(proc, timeout_s=120):
    out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, out, err


def summary_written(out):
    path = out / "summary.json"
    try:
        return json.loads(path.read_text())["outcome"] != "running"
    except (OSError, ValueError, KeyError):
        return False


def catches(pid: int, sig: signal.Signals) -> bool:
    """Whether process ``pid`` has a handler installed for ``sig`` (Linux: SigCgt in /proc)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            mask = next(int(line.split()[1], 16) for line in f if line.startswith("SigCgt:"))
    except (OSError, StopIteration):
        return False
    return bool(mask >> (sig - 1) & 1)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads signal handlers from /proc (Linux)")
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_signal_during_import_is_quiet(tmp_path, sig):
    """Nothing has started: the process ends without a traceback and leaves no half run.

    The signal goes once the CLI module has installed its start-up handlers (SIGTERM caught: Python
    itself never catches it), so the moment is set by the process, not by a sleep: before that,
    the interpreter is still compiling the CLI and Python's own KeyboardInterrupt applies. Usually
    the CLI is then still importing; on a fast machine it may be further, and the run must then
    end completely (checked below)."""
    cfg = write_config(tmp_path, sim_config())
    proc = start_cli("run", cfg, "--output", tmp_path / "out")
    wait_for(lambda: catches(proc.pid, signal.SIGTERM), proc=proc)
    proc.send_signal(getattr(signal, sig))
    rc, _, err = finish(proc)
    assert "Traceback" not in err, err
    assert rc in (STATUS[sig], -getattr(signal, sig)), (rc, err)
    summary = tmp_path / "out" / "summary.json"
    if summary.exists():  # the signal came later than meant: then the ending must be complete
        saved = json.loads(summary.read_text())
        assert saved["outcome"] != "running", "the run folder was made but the run never ended"
        check_safe_ending(tmp_path / "out", started=saved.get("flight_time_s") is not None)  # timed once started


def test_only_the_mononav_command_installs_the_start_up_handlers(tmp_path):
    """The start-up window's handlers (quit at once, one line) belong to the ``mononav`` process
    alone. Another program whose script is a ``__main__.py`` (``python -m pytest``) importing the
    CLI keeps Python's KeyboardInterrupt: its Ctrl-C used to end it with os._exit(130)."""
    import subprocess
    import sys

    from mononav_core.cli import _started_as_cli
    from reliability_helpers import cli_env

    assert _started_as_cli("/usr/local/bin/mononav") and _started_as_cli("/venv/lib/site-packages/mononav_core/__main__.py")
    assert not _started_as_cli("/venv/lib/site-packages/pytest/__main__.py") and not _started_as_cli("-c")
    script = tmp_path / "__main__.py"
    script.write_text("import signal\nimport mononav_core.cli\n"
                      "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=cli_env())
    assert done.stdout.strip() == "True", (done.stdout, done.stderr)


@pytest.mark.parametrize("sig, moment", [
    ("SIGHUP", "warm start"),
    ("SIGTERM", "mid-flight"),
    ("SIGINT", "mid-flight"),
])
def test_signal_lands_and_saves(tmp_path, sig, moment):
    if moment == "warm start":  # the first straight plan never returns
        fault, ready = {"target": "planner", "kind": "hang", "method": "straight_plan", "at_frame": 0}, 1
    else:  # the depth plugin hangs a few frames into the flight
        fault, ready = {"target": "depth", "kind": "hang", "at_frame": FIRST_FRAME + 4}, 4
    out = tmp_path / "out"
    cfg = write_config(tmp_path, sim_config(faults=[fault], run={"max_time_s": 60}))
    proc = start_cli("run", cfg, "--output", out)
    wait_for(lambda: len(csv_rows(out / "frames.csv")) >= ready, proc=proc)
    time.sleep(0.3)  # inside the hang
    proc.send_signal(getattr(signal, sig))
    rc, stdout, err = finish(proc)
    assert rc == STATUS[sig], (rc, err)
    saved = check_safe_ending(out)
    assert saved["outcome"] == "interrupted" and sig in saved["reason"] or saved["reason"].startswith("interrupted by the user")
    assert "Traceback" not in err
    assert (out / "map.npz").exists() or saved["artifacts"].get("map")


def test_sigterm_mid_playback_lands_and_saves(tmp_path):
    """The dataset vehicle: the same ending (its hover and land are bookkeeping, still recorded)."""
    out = tmp_path / "out"
    cfg = write_config(tmp_path, dataset_config(faults=[{"target": "depth", "kind": "hang", "at_frame": 3}]))
    proc = start_cli("run", cfg, "--output", out)
    wait_for(lambda: len(csv_rows(out / "frames.csv")) >= 3, proc=proc)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    rc, _, err = finish(proc)
    assert rc == 143 and "Traceback" not in err, (rc, err)
    saved = check_safe_ending(out)
    assert saved["outcome"] == "interrupted" and saved["frames"] == 3


@pytest.mark.parametrize("signals_sent", [["SIGTERM"], ["SIGINT", "SIGINT"]], ids=["SIGTERM", "double-SIGINT"])
def test_signal_while_saving_is_deferred_until_everything_is_saved(tmp_path, signals_sent):
    out = tmp_path / "out"
    # The map's save blocks 8 s: the signals below go out inside it (sent as soon as the first
    # summary, written before the map, is seen) unless this process is starved for 8 s; and it is
    # below run.ending.signal_grace_s (10 s), after which a deferred signal abandons the save.
    faults = [{"target": "map", "kind": "hang", "method": "save", "duration_s": 8.0}]
    cfg = write_config(tmp_path, sim_config(faults=faults, run={"max_time_s": 3}))
    proc = start_cli("run", cfg, "--output", out)
    wait_for(lambda: summary_written(out), proc=proc)  # the first summary is written before the map
    for sig in signals_sent:
        assert proc.poll() is None, "the run ended before the signal"
        proc.send_signal(getattr(signal, sig))
    rc, _, err = finish(proc)
    assert rc == STATUS[signals_sent[0]], (rc, err)
    assert "received while landing and saving; finishing that first" in err
    saved = check_safe_ending(out)
    assert saved["outcome"] == "timeout"  # the flight had ended; the signal only waited for the saving
    assert "Traceback" not in err
    if len(signals_sent) == 1 or "map" in saved["artifacts"]:  # two signals that arrive together are one
        assert "map" in saved["artifacts"], saved
    else:  # a second Ctrl-C abandons the call in progress at once (the summary is still written, and says so)
        assert saved["artifact_errors"]["map"].startswith("abandoned after SIGINT"), saved


def test_plugin_fault_exit_status_and_one_line(tmp_path):
    out = tmp_path / "out"
    cfg = write_config(tmp_path, sim_config(faults=[{"target": "depth", "kind": "raise", "at_frame": FIRST_FRAME + 2}]))
    rc, stdout, err = finish(start_cli("run", cfg, "--output", out))
    assert rc == 1
    lines = err.strip().splitlines()
    assert lines[-1].startswith("mononav: error: depth plugin 'toy-truth' failed on frame ") and "Traceback" not in err
    assert "outcome=error" in stdout
    check_safe_ending(out)


def test_three_concurrent_runs_never_share_a_folder(tmp_path):
    cfg = write_config(tmp_path, sim_config(run={"max_time_s": 2}))
    procs = [start_cli("run", cfg) for _ in range(3)]
    results = [finish(p) for p in procs]
    assert [rc for rc, _, _ in results] == [0, 0, 0], [err for _, _, err in results]
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 3
    printed = sorted(line.split("outputs: ", 1)[1] for _, out, _ in results for line in out.splitlines()
                     if line.startswith("outputs: "))
    assert printed == sorted(str(f) for f in folders)
    for folder in folders:
        check_safe_ending(folder)


def test_full_disk_is_one_line_from_the_cli(tmp_path):
    """No room for the run summary: one line naming it, never a traceback or a torn file."""
    with small_tmpfs(tmp_path / "disk", "1m") as disk:
        fill_up(disk)
        cfg = write_config(tmp_path, sim_config())
        rc, _, err = finish(start_cli("run", cfg, "--output", disk / "run"))
        assert rc in (1, 2) and "Traceback" not in err, (rc, err)
        assert err.strip().splitlines()[-1] == (f"mononav: error: {disk / 'run' / 'summary.json'}: cannot write the run "
                                                "summary (No space left on device)"), err
        assert not (disk / "run" / "summary.json").exists()
