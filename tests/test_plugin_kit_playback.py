"""The dataset commands find their player by capability (``playback``), not by plugin name,
and treat their output folders carefully (issue 14 D15/D16)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import mononav_fixture
from mononav_core.cli import main
from mononav_core.commands.reconstruct import RECORDED_DEPTH, find_player, reconstruct, recording_config, \
    registry_with_recorded_depth
from mononav_core.errors import ConfigError
from mononav_core.interfaces import PLAYBACK, PlaybackRequest
from mononav_core.plugins import PluginRegistry

dataset_module = pytest.importorskip("mononav_vehicles.dataset", reason="mononav-vehicles is not installed")

FAST = ["--set", "depth.type=recorded", "--set", "map.type=occupancy", "--set", "retarget.camera=auto"]


class Tape(dataset_module.DatasetVehicle):
    """A third party's player under another name (it reuses the dataset vehicle's reading)."""


def _registry(*, disabled=("dataset",), extra=True):
    reg = PluginRegistry(disabled=disabled)
    if extra:
        reg.register("vehicles", "tape", Tape, distribution="mononav-tape")
    return registry_with_recorded_depth(reg)


def test_player_is_found_by_capability_not_by_name(tmp_path):
    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=3)
    reg = _registry()
    assert find_player(reg) == "tape"
    config = recording_config(rec, None, FAST[1::2], reg, PlaybackRequest(rec, max_frames=2), use_recorded_depth=True)
    assert config.components["vehicle"].name == "tape" and config.components["vehicle"].cls is Tape
    summary = reconstruct(config, tmp_path / "out")
    assert summary["frames"] == 2 and summary["dataset"] == str(rec.resolve())
    assert summary["plugins"]["vehicle"] == "tape" and summary["plugins"]["depth"] == RECORDED_DEPTH


def test_no_player_or_several_players_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="no installed vehicle plugin provides 'playback'"):
        find_player(_registry(extra=False))
    with pytest.raises(ConfigError, match=r"several vehicle plugins play recordings \(dataset, tape\); choose one with --player"):
        find_player(_registry(disabled=()))
    assert find_player(_registry(disabled=()), "tape") == "tape"
    reg = _registry(disabled=())
    names = [n for n in reg.names("vehicles") if PLAYBACK not in reg.load("vehicles", n).provides]
    if names:
        with pytest.raises(ConfigError, match="does not play recordings"):
            find_player(reg, names[0])


def test_output_that_is_a_file_and_dataset_that_is_a_file(tmp_path, capsys):
    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=2)
    (tmp_path / "file").write_text("x")
    assert main(["reconstruct", str(rec), "--use-recorded-depth", "--output", str(tmp_path / "file"), *FAST[2:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--output is a file, expected a folder" in err[0]
    assert main(["reconstruct", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a file, expected a recording folder" in err[0]


def test_existing_outputs_are_refused_unless_overwrite_and_never_merged(tmp_path, capsys):
    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=4)
    out = tmp_path / "out"
    args = ["reconstruct", str(rec), "--use-recorded-depth", "--output", str(out), *FAST[2:]]
    assert main(args) == 0, capsys.readouterr().err
    assert len(list((out / "kinect-rgb-images").iterdir())) == 4
    capsys.readouterr()
    assert main([*args, "--max-frames", "2"]) == 2
    err = capsys.readouterr().err
    assert "already holds outputs of an earlier run" in err and "--overwrite" in err
    assert main([*args, "--max-frames", "2", "--overwrite"]) == 0
    assert len(list((out / "kinect-rgb-images").iterdir())) == 2  # no stale frames of the first run
    assert json.loads((out / "reconstruct.json").read_text())["frames"] == 2
    # replay's own outputs follow the same rule
    r = tmp_path / "replay"
    rargs = ["replay", str(rec), "--use-recorded-depth", "--no-draw", "--output", str(r), *FAST[2:]]
    assert main(rargs) == 0, capsys.readouterr().err
    capsys.readouterr()
    assert main(rargs) == 2 and "already holds outputs" in capsys.readouterr().err
    assert main([*rargs, "--overwrite"]) == 0


def test_a_vehicle_that_declares_playback_but_cannot_is_one_line():
    from mononav_core.errors import PluginError
    from mononav_core.interfaces import PLAYBACK, PlaybackRequest, Vehicle

    class Forgetful(Vehicle):
        provides = frozenset({PLAYBACK})

    with pytest.raises(PluginError, match="Forgetful cannot play recordings: it declares it but does not implement"):
        Forgetful.playback_params(PlaybackRequest(Path("rec")))
