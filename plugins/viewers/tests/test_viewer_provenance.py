"""The recording says where it came from (issue 26 item 9): flight.rrd, written by a run's viewer
or by ``mononav view``, carries the ``mononav`` recording property with the provenance block
summary.json has (version, commit in a checkout, date, command line, config hash), read back
with Rerun's own CLI. The commands run through ``main`` with ``sys.argv`` as the ``mononav``
script sets it, so the command line is known."""

from __future__ import annotations

import datetime as dt
import json
import shlex
import sys
from pathlib import Path

import pytest

from mononav_core.cli import main
from mononav_rerun.readback import properties
from provenance_helpers import check_commit, file_sha256, utc_now  # the core tests' checks

REPO = Path(__file__).resolve().parents[3]
DEFAULT = REPO / "configs" / "default.yaml"


def typed(monkeypatch: pytest.MonkeyPatch, args: list[str]) -> str:
    monkeypatch.setattr(sys, "argv", ["/usr/local/bin/mononav", *args])
    return shlex.join(["mononav", *args])


def same_text(read: str, written: str) -> bool:
    """Rerun's table cuts a cell after 100 characters and ends it in '…'."""
    return read == written or (read.endswith("…") and len(read) > 60 and written.startswith(read[:-1]))


def check_recorded(prop: dict[str, str], command_line: str, since: dt.datetime, config_sha256: str) -> None:
    from mononav_core import __version__

    assert prop["mononav_version"] == __version__, prop
    assert same_text(prop["command_line"], command_line), (prop["command_line"], command_line)
    assert prop["config_sha256"] == config_sha256, prop
    date = dt.datetime.fromisoformat(prop["date_utc"])
    assert since.replace(microsecond=0) <= date <= utc_now(), prop
    check_commit(prop.get("git_commit"))  # absent (None) only outside a git checkout


@pytest.mark.slow  # a 1 s flight and a rebuilt recording (main(args): the conftest rule does not see the command)
def test_flight_rrd_and_mononav_view_carry_provenance(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    args = ["run", str(DEFAULT), "--set", "run.max_time_s=1", "--set", "output.progress=off",
            "--set", "output.record_frames=false", "--viewer", "rerun:save", "--output", str(out)]
    command, since = typed(monkeypatch, args), utc_now()
    assert main(args) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    recorded = properties(out / "flight.rrd")
    check_recorded(recorded, command, since, file_sha256(out / "config.yaml"))
    # The same block as the summary's (the summary's date is the run's end, the recording's its start).
    flown = summary["provenance"]
    assert recorded.get("git_commit") == flown["git_commit"]
    assert (recorded["mononav_version"], recorded["config_sha256"]) == (flown["mononav_version"], flown["config_sha256"])
    assert recorded["date_utc"] <= flown["date_utc"]

    # `mononav view` rebuilds a recording from the run folder: its own command, the run's config hash.
    rrd = tmp_path / "view.rrd"
    view = ["view", str(out), "--rebuild", "--mode", "save", "--output", str(rrd)]
    command, since = typed(monkeypatch, view), utc_now()
    assert main(view) == 0, capsys.readouterr().err
    check_recorded(properties(rrd), command, since, flown["config_sha256"])


def test_a_recording_without_the_property_reads_back_empty(tmp_path):
    import rerun as rr

    rec = rr.RecordingStream("mononav", recording_id="bare", send_properties=False)
    rec.save(str(tmp_path / "bare.rrd"))
    rec.log("events", rr.TextLog("nothing else"))
    rec.flush()
    rec.disconnect()
    assert properties(tmp_path / "bare.rrd") == {}
