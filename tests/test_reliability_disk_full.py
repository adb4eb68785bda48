"""A full disk, command by command (issue 24 N5 N6 N7, item 3): ``run`` (with and without the
viewer's ``flight.rrd``), ``replay`` (its PNG frames and MP4), ``reconstruct``, ``bench``,
``view`` and ``export``, each on a small tmpfs filled up to a few kilobytes.

Each must end with one line ``mononav: error: ... No space left on device ...`` as the last line
of stderr, no traceback, an exit status other than 0, no temporary file left, and nothing torn
under a real name: every file a report lists exists and reads whole (JSON parses, a PLY holds the
bytes its header promises, an ``.rrd`` ends in Rerun's footer, an MP4's boxes tile the file).
Skipped where no tmpfs can be mounted (not root, or a container without the right)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from core_helpers import write_toy_config
from reliability_helpers import ORACLE_RUN, cli_env, fill_leaving, small_tmpfs

ENOSPC = "No space left on device"

# A small simulated flight with a recording (replay / view / export read it); oracle depth: the
# helpers' short flight, 1.5 simulated s.
SIM_RUN = {**ORACLE_RUN, "run": {**ORACLE_RUN["run"], "max_time_s": 1.5}}


@contextlib.contextmanager
def full_disk(folder: Path, size: str, leave_bytes: int):
    """A tmpfs of ``size`` at ``folder``, filled but for ``leave_bytes`` (skipped where none can be mounted)."""
    with small_tmpfs(folder, size) as disk:
        fill_leaving(disk, leave_bytes)
        yield disk


def cli(*args, cwd=None, timeout=600, viewer=False) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mononav_core.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=cli_env(viewer=viewer), timeout=timeout)


def check_full_disk_error(res: subprocess.CompletedProcess, names: str = "") -> str:
    """The command failed in one clean line naming the full disk (and ``names``, when given)."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode not in (0, None), (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    assert lines and lines[-1].startswith("mononav: error: "), res.stderr[-2000:]
    assert ENOSPC in lines[-1], lines[-1]
    assert names in lines[-1], lines[-1]
    return lines[-1]


def ply_whole(path: Path) -> bool:
    """A binary PLY holds exactly the bytes its header promises (an ASCII one: is not checked further)."""
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if end < 0:
        return False
    header = data[:end].decode("ascii", "replace").splitlines()
    if not any(ln.startswith("format binary") for ln in header):
        return True
    sizes = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
             "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
    total, count, props = 0, 0, 0
    for ln in header + ["element end 0"]:
        parts = ln.split()
        if parts[:1] == ["element"]:
            total += count * props
            count, props = int(parts[2]), 0
        elif parts[:1] == ["property"]:
            if parts[1] == "list":
                return True  # face lists vary in length: not checked here
            props += sizes[parts[1]]
    return len(data) - (end + len(b"end_header\n")) == total


def no_torn_files(folder: Path) -> None:
    """No temporary file left, and every file that exists is whole (by its kind)."""
    from mononav_core.commands.replay import mp4_incomplete

    if not folder.exists():
        return
    left = [p for p in folder.rglob("*") if ".tmp" in p.name]
    assert not left, left
    for p in folder.rglob("*"):
        if not p.is_file() or p.name == "filler":
            continue
        if p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".ply":
            assert ply_whole(p), p
        elif p.suffix == ".rrd":
            assert b"RRF2FOOT" in p.read_bytes()[-12:], p
        elif p.suffix == ".mp4":
            assert mp4_incomplete(p) is None, p
        elif p.suffix == ".png":
            assert p.read_bytes().endswith(b"IEND\xaeB`\x82"), p
        elif p.suffix == ".jpg":
            assert p.read_bytes().endswith(b"\xff\xd9"), p


def listed_files_exist(summary: dict, folder: Path) -> None:
    """Everything a summary lists as written exists (and is whole: checked by ``no_torn_files``)."""
    def paths(value):
        if isinstance(value, str) and value.startswith(str(folder)):
            yield Path(value)
        elif isinstance(value, list):
            for v in value:
                yield from paths(v)
        elif isinstance(value, dict):
            for v in value.values():
                yield from paths(v)
    for p in paths(summary.get("artifacts") or summary.get("outputs") or {}):
        assert p.exists(), f"{p} is listed as written but is not there"


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory) -> Path:
    from mononav_core.config import resolve_config
    from mononav_core.plugins import PluginRegistry
    from mononav_core.runner import execute_run

    root = tmp_path_factory.mktemp("disk-full-run")
    registry = PluginRegistry()
    config = resolve_config(SIM_RUN, registry, source="<sim>", config_dir=root)
    summary, _ = execute_run(config, registry, root / "run", load_installed_hooks=False)
    assert summary["frames"] >= 4, summary
    return root / "run"


# -- run ------------------------------------------------------------------------------------------

def test_run_on_a_full_disk_is_one_line_and_not_exit_0(tmp_path):
    """The flight goes on without its log (it does not depend on it), lands, and the command
    then says that not every output was written (it exited 0 silently before)."""
    config = write_toy_config(tmp_path, run={"max_time_s": 20})
    with full_disk(tmp_path / "disk", "2m", 160 * 1024) as disk:
        res = cli("run", config, "--output", disk / "run")
        check_full_disk_error(res, "not every output was written")
        saved = json.loads((disk / "run" / "summary.json").read_text())
        assert saved["outcome"] == "goal_reached" and saved["record_errors"], saved
        listed_files_exist(saved, disk / "run")
        no_torn_files(disk / "run")


def test_run_with_the_viewer_on_a_full_disk_keeps_no_torn_flight_rrd(tmp_path):
    """The viewer's flight.rrd (24 N5): Rerun's file sink writes a temporary name; a recording
    without Rerun's footer is removed, the run exits 1 naming flight.rrd, and the run still ends
    (Rerun's disconnect never returns on a full disk: the end is bounded)."""
    config = tmp_path / "sim.yaml"
    config.write_text(yaml.safe_dump({**SIM_RUN, "run": {**SIM_RUN["run"], "max_time_s": 2.0}}))
    with full_disk(tmp_path / "disk", "3m", 600 * 1024) as disk:
        res = cli("run", config, "--viewer", "rerun:save", "--output", disk / "run", timeout=400, viewer=True)
        line = check_full_disk_error(res)
        assert "flight.rrd" in line or "not every output was written" in line, line
        assert not (disk / "run" / "flight.rrd").exists() or b"RRF2FOOT" in (disk / "run" / "flight.rrd").read_bytes()[-12:]
        saved = json.loads((disk / "run" / "summary.json").read_text())
        assert "flight.rrd" in " ".join(saved.get("hook_errors") or []), saved.get("hook_errors")
        listed_files_exist(saved, disk / "run")
        no_torn_files(disk / "run")


# -- replay, reconstruct, view, export ----------------------------------------------------------

def test_replay_on_a_full_disk_keeps_no_torn_frame_or_video(tmp_path, sim_run):
    with full_disk(tmp_path / "disk", "1m", 120 * 1024) as disk:
        res = cli("replay", sim_run, "--set", "depth={type: multiview}", "--output", disk / "replay")
        check_full_disk_error(res, str(disk / "replay"))
        assert not (disk / "replay" / "replay.json").exists()  # nothing reads as a finished replay
        assert not (disk / "replay" / "replay.mp4").exists()
        no_torn_files(disk / "replay")


def test_replay_video_is_written_through_a_temporary_name(tmp_path, sim_run):
    """With room, the MP4 is complete (its boxes tile the file, with its moov index) and no
    temporary file is left."""
    from mononav_core.commands.replay import mp4_incomplete

    res = cli("replay", sim_run, "--set", "depth={type: multiview}", "--output", tmp_path / "replay")
    assert res.returncode == 0, res.stderr[-2000:]
    assert mp4_incomplete(tmp_path / "replay" / "replay.mp4") is None
    assert not [p for p in (tmp_path / "replay").rglob("*") if ".tmp" in p.name]


def test_reconstruct_on_a_full_disk_from_the_command_line(tmp_path, sim_run):
    with full_disk(tmp_path / "disk", "1m", 48 * 1024) as disk:
        res = cli("reconstruct", sim_run / "recording", "--set", "depth={type: multiview}", "--output", disk / "rec")
        check_full_disk_error(res, str(disk / "rec"))
        assert not (disk / "rec" / "reconstruct.json").exists()
        no_torn_files(disk / "rec")


def test_view_on_a_full_disk_keeps_no_torn_rrd(tmp_path, sim_run):
    with full_disk(tmp_path / "disk", "1m", 64 * 1024) as disk:
        res = cli("view", sim_run, "--mode", "save", "--output", disk / "flight.rrd")
        check_full_disk_error(res, "flight.rrd")
        assert not (disk / "flight.rrd").exists()
        no_torn_files(disk)


def test_export_on_a_full_disk_keeps_no_torn_mcap(tmp_path, sim_run):
    with full_disk(tmp_path / "disk", "1m", 32 * 1024) as disk:
        res = cli("export", sim_run, "--output", disk / "run.mcap")
        check_full_disk_error(res, "run.mcap")
        assert not (disk / "run.mcap").exists()
        no_torn_files(disk)


# -- bench ----------------------------------------------------------------------------------------

def test_bench_on_a_full_disk_from_the_command_line(tmp_path):
    """The bench's own tests (test_reliability_bench.py) cover rows, reports and --keep-runs in
    process; this is the command line, flying, with the disk filling while it writes."""
    base = tmp_path / "sim.yaml"
    base.write_text(yaml.safe_dump({**SIM_RUN, "run": {**SIM_RUN["run"], "max_time_s": 1.0}}))
    suite = tmp_path / "suite.yaml"
    suite.write_text(yaml.safe_dump({
        "base": str(base), "seeds": [0, 1, 2, 3], "cases": [{"name": "hall", "family": "straight-hallway"}],
        "variants": {"default": []}}))
    with full_disk(tmp_path / "disk", "1m", 200 * 1024) as disk:
        res = cli("bench", suite, "--workers", "0", "--keep-runs", "--out", disk / "out", "--no-progress", "--no-png")
        check_full_disk_error(res)
        no_torn_files(disk / "out")
        jsonl = disk / "out" / "episodes.jsonl"
        rows = [json.loads(r) for r in jsonl.read_text().splitlines()] if jsonl.exists() else []
        # Whole rows only; an episode whose run folder could not be written is an error row saying why.
        assert all(ENOSPC in r["failure"] for r in rows if r["outcome"] == "error"), rows
