"""Every output says where it came from (issue 26 item 9): replay.json, reconstruct.json, a
bench's suite.json and report carry the provenance block summary.json has (version, commit in a
checkout, date, command line, resolved config hash). The commands run through ``main`` with
``sys.argv`` as the ``mononav`` script would have it, so the recorded command line is checked
exactly. The .rrd's properties are checked in plugins/viewers/tests."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import pytest

from mononav_core.cli import main
from provenance_helpers import check_provenance, file_sha256, utc_now

TUM_SETTINGS = ["--use-recorded-depth", "--set", "map.type=occupancy", "--set", "retarget.camera=auto"]


def as_typed(monkeypatch: pytest.MonkeyPatch, args: list[str]) -> str:
    """``sys.argv`` of ``mononav ARGS`` typed in a shell; returns the line as typed."""
    monkeypatch.setattr(sys, "argv", ["/usr/local/bin/mononav", *args])
    return shlex.join(["mononav", *args])


@pytest.fixture
def tum(tmp_path: Path) -> Path:
    import tum_fixture

    tum_fixture.write_tum(tmp_path / "tum", n=5)
    return tmp_path / "tum"


def test_reconstruct_json_carries_provenance(tum, tmp_path, monkeypatch, capsys):
    out = tmp_path / "rec"
    args = ["reconstruct", str(tum), "--output", str(out), *TUM_SETTINGS]
    typed, since = as_typed(monkeypatch, args), utc_now()
    assert main(args) == 0, capsys.readouterr().err
    report = json.loads((out / "reconstruct.json").read_text())
    check_provenance(report["provenance"], typed, since, file_sha256(out / "config.yaml"))


def test_replay_json_carries_provenance(tum, tmp_path, monkeypatch, capsys):
    out = tmp_path / "replay"
    args = ["replay", str(tum), "--no-draw", "--output", str(out), *TUM_SETTINGS]
    typed, since = as_typed(monkeypatch, args), utc_now()
    assert main(args) == 0, capsys.readouterr().err
    report = json.loads((out / "replay.json").read_text())
    assert report["steps"] == 5
    check_provenance(report["provenance"], typed, since, file_sha256(out / "config.yaml"))


# ---------- the bench: suite.json and the report ----------

def bench_suite(folder: Path, clearance: str = "0.35") -> Path:
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    body = {"base": str(Path(__file__).resolve().parents[1] / "configs" / "default.yaml"), "seeds": [0, 1],
            "cases": [{"family": "straight-hallway", "world": {"obstacles": []}}],
            "variants": {"default": [], "careful": [f"planner.min_clearance_m={clearance}"]}}
    (folder / "suite.yaml").write_text(yaml.safe_dump(body, sort_keys=False))
    return folder / "suite.yaml"


@pytest.fixture
def no_flight(monkeypatch: pytest.MonkeyPatch) -> None:
    """Episodes end at once with a timeout row: the results folder is under test, not the flight."""
    import os

    import mononav_core.bench.execute as execute

    def fake(task: dict) -> dict:
        row = {k: task[k] for k in ("case", "family", "expect", "variant", "seed", "overrides")}
        row.update(outcome="timeout", summary={"outcome": "timeout", "progress_to_goal": 0.5, "collisions": 0},
                   failure=None, wall_s=0.01, node=None, pid=os.getpid(), run_dir=None)
        return row

    monkeypatch.setattr(execute, "run_episode", fake)


def test_suite_config_hash_follows_the_configs(tmp_path):
    from mononav_core.bench.results import suite_config_hash
    from mononav_core.bench.suite import load_suite

    one = suite_config_hash(load_suite(bench_suite(tmp_path / "a"), check=False))
    assert one == suite_config_hash(load_suite(bench_suite(tmp_path / "b"), check=False))  # same configs, same hash
    assert one != suite_config_hash(load_suite(bench_suite(tmp_path / "c", clearance="0.4"), check=False))


def test_suite_json_and_report_carry_provenance(tmp_path, monkeypatch, capsys, no_flight):
    from mononav_core.bench.results import suite_config_hash
    from mononav_core.bench.suite import load_suite

    suite, out = bench_suite(tmp_path), tmp_path / "out"
    args = ["bench", str(suite), "--workers", "0", "--out", str(out), "--no-progress", "--no-png"]
    typed, since = as_typed(monkeypatch, args), utc_now()
    assert main(args) == 0, capsys.readouterr().err
    manifest = json.loads((out / "suite.json").read_text())
    suite_hash = suite_config_hash(load_suite(suite, check=False))
    check_provenance(manifest["provenance"], typed, since, suite_hash)
    assert "earlier_provenance" not in manifest
    report = json.loads((out / "report.json").read_text())
    check_provenance(report["provenance"], typed, since, suite_hash)  # the bench wrote its report
    assert report["flown_with"] == [manifest["provenance"]]

    # Resumed later (here with nothing left to fly) and reported by its own command: each says so.
    resume = [*args, "--resume"]
    resumed, since2 = as_typed(monkeypatch, resume), utc_now()
    assert main(resume) == 0, capsys.readouterr().err
    again = json.loads((out / "suite.json").read_text())
    check_provenance(again["provenance"], resumed, since2, suite_hash)
    assert again["earlier_provenance"] == [manifest["provenance"]]
    report_args = ["bench", "report", str(out), "--no-png"]
    typed_report = as_typed(monkeypatch, report_args)
    assert main(report_args) == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    check_provenance(report["provenance"], typed_report, since2, suite_hash)
    assert report["flown_with"] == [manifest["provenance"], again["provenance"]]
    md = (out / "report.md").read_text()
    assert f"- report written by MonoNav {report['provenance']['mononav_version']}" in md
    assert f"`{typed_report}`; suite config `{suite_hash}`" in md
    assert md.count("- flown by MonoNav ") == 2 and f"`{resumed}`" in md
