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
