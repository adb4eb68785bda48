"""The run folder under faults (issue 14): a fresh folder per run, CSV rows on disk as they are
written, complete-or-absent files, and a valid summary.json even on a full disk."""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from core_helpers import run_cli, write_toy_config
from reliability_helpers import fill_leaving, small_tmpfs
from mononav_core.config import load_config
from mononav_core.errors import InputError
from mononav_core.hooks import hookimpl
from mononav_core.recorder import CsvLog, RecorderError, claim_run_folder, unique_run_folder
from mononav_core.runner import execute_run


def fly(tmp_path, registry, out, extra=(), **sections):
    cfg = load_config(write_toy_config(tmp_path, **sections), registry)
    return execute_run(cfg, registry, out, extra_plugins=extra, load_installed_hooks=False)


def check_run_folder(out: Path, summary: dict) -> None:
    """Everything the folder holds is complete and loadable."""
    saved = json.loads((out / "summary.json").read_text())
    assert saved["outcome"] == summary["outcome"]
    for name in ("steps.csv", "frames.csv"):
        with open(out / name, newline="") as f:
            rows = list(csv.reader(f))
        assert rows and all(len(r) == len(rows[0]) for r in rows), name
    for jpg in (out / "recording").rglob("*.jpg"):
        assert cv2.imread(str(jpg)) is not None, jpg
    for pose in (out / "recording").rglob("*.pose.txt"):
        assert np.loadtxt(pose).shape == (4, 4), pose
    assert not list(out.rglob(".*.tmp*")), "a temporary file was left behind"


# -- D5: output folder that is a file or cannot be made ----------------------------------------
def test_output_that_is_a_file_is_one_line(tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    with pytest.raises(InputError, match=r"taken: exists and is not a folder"):
        claim_run_folder(blocker)
    with pytest.raises(InputError, match=r"taken/run: cannot create the run folder \(Not a directory\)"):
        claim_run_folder(blocker / "run")


def test_cli_run_into_a_file_exits_2_with_one_line(tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    res = run_cli("run", write_toy_config(tmp_path), "--output", blocker)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [f"mononav: error: {blocker}: exists and is not a folder; "
                                               "set output.dir or --output to a folder"]


# -- D16: a used folder is never merged into ---------------------------------------------------
def test_used_run_folder_is_refused_unless_overwrite(tmp_path, registry):
    out = tmp_path / "run"
    fly(tmp_path, registry, out, run={"max_time_s": 3})
    stale = out / "recording" / "crazyflie-rgb-images" / "crazyflie_frame-009999.rgb.jpg"
    stale.write_bytes(b"old")
    with pytest.raises(InputError, match="run folder exists and is not empty"):
        claim_run_folder(out)
    keep = out / "notes.txt"
    keep.write_text("mine")
    claim_run_folder(out, overwrite=True)
    assert not stale.exists() and not (out / "summary.json").exists() and keep.read_text() == "mine"


def test_unique_run_folder_claims_by_mkdir(tmp_path):
    base = tmp_path / "runs" / "20261215-2200-cfg"
    got = [unique_run_folder(base) for _ in range(3)]
    assert [p.name for p in got] == ["20261215-2200-cfg", "20261215-2200-cfg-2", "20261215-2200-cfg-3"]
    assert all(p.is_dir() for p in got)


# -- D21: rows reach the disk as they are written ----------------------------------------------
class ReadsStepsDuringTheRun:
    def __init__(self, folder):
        self.folder, self.seen = folder, []

    @hookimpl(trylast=True)
    def mononav_step(self, run, record):
        with open(self.folder / "steps.csv") as f:
            self.seen.append(len(f.read().splitlines()) - 1)


def test_csv_rows_are_on_disk_while_the_run_goes_on(tmp_path, registry):
    out = tmp_path / "run"
    reader = ReadsStepsDuringTheRun(out)
    fly(tmp_path, registry, out, extra=[reader], run={"max_time_s": 3})
    assert reader.seen and reader.seen == list(range(1, len(reader.seen) + 1))


def test_csv_rows_survive_os_exit(tmp_path):
    script = (
        "import os, sys\n"
        "from mononav_core.recorder import CsvLog\n"
        f"log = CsvLog({str(tmp_path / 'x.csv')!r}, ['a', 'b'])\n"
        "for i in range(5): log.write([i, 'r'])\n"
        "os._exit(9)\n"
    )
    assert subprocess.run([os.sys.executable, "-c", script]).returncode == 9
    assert (tmp_path / "x.csv").read_text().splitlines() == ["a,b", *(f"{i},r" for i in range(5))]


def test_csv_write_failure_keeps_whole_rows(tmp_path):
    log = CsvLog(tmp_path / "x.csv", ["a"])
    log.write([1])
    os.close(log._fd)  # the next write fails the way a vanished disk does
    log._fd = os.open("/dev/full", os.O_WRONLY)
    assert log.write([2]) is False and "after 1 rows" in log.error
    assert log.write([3]) is False
    assert (tmp_path / "x.csv").read_bytes() == b"a\r\n1\r\n"


# -- D17: disk full ------------------------------------------------------------------------------
@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs (needs mount rights: root in a container that allows it)."""
    with small_tmpfs(tmp_path / "disk", "2m") as disk:
        yield disk


def test_disk_full_mid_run_keeps_a_valid_summary_and_whole_files(tmp_path, registry, small_disk):
    fill_leaving(small_disk, 160 * 1024)  # room for the reservation, the CSVs and a few frames
    out = small_disk / "run"
    summary, _ = fly(tmp_path, registry, out, run={"max_time_s": 20})
    assert summary["outcome"] == "goal_reached"  # the flight does not depend on the log
    assert "recording" in summary["record_errors"] and "No space left" in summary["record_errors"]["recording"]
    check_run_folder(out, summary)
    saved = json.loads((out / "summary.json").read_text())
    assert saved["record_errors"] == summary["record_errors"]
    frames = len(list((out / "recording" / "crazyflie-rgb-images").glob("*.jpg")))
    assert 0 < frames < summary["frames"]
    from mononav_core.datasets.mononav import read_mononav

    assert len(read_mononav(out / "recording")) == frames  # strict reading: every frame is whole


def test_disk_full_before_the_run_is_one_line(tmp_path, registry, small_disk):
    fill_leaving(small_disk, 0)
    with pytest.raises(RecorderError) as info:
        fly(tmp_path, registry, small_disk / "run")
    assert str(info.value) == f"{small_disk / 'run' / 'summary.json'}: cannot write the run summary (No space left on device)"
    assert not (small_disk / "run" / "summary.json").exists()  # absent, never torn


def test_write_summary_is_strict_json_of_reserved_size(tmp_path):
    from mononav_core.recorder import SUMMARY_RESERVED_BYTES, write_summary

    path = write_summary(tmp_path, {"a": float("nan"), "b": np.float32(1.5), "c": [np.inf, 2], "d": np.arange(2)})
    assert json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}")) == {
        "a": None, "b": 1.5, "c": [None, 2], "d": [0, 1]}
    assert path.stat().st_size == SUMMARY_RESERVED_BYTES
