"""``mononav primitives CONFIG --plot FILE.png`` (hook plugin primitives-cli)."""

from __future__ import annotations

import argparse

import pytest

from mononav_core.cli import main
from mononav_core.hooks import make_plugin_manager


def _config(tmp_path, planner_lines):
    path = tmp_path / "run.yaml"
    path.write_text("planner:\n" + "".join(f"  {line}\n" for line in planner_lines))
    return path


def test_hook_adds_the_command(tmp_path):
    from mononav_planners import cli_hooks

    pm = make_plugin_manager(load_installed=False)
    pm.register(cli_hooks)
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    pm.hook.mononav_add_commands(subparsers=sub, registry=None)
    args = parser.parse_args(["primitives", str(_config(tmp_path, ["type: primitives"])), "--plot", str(tmp_path / "a.png")])
    assert args.func(args) == 0
    assert (tmp_path / "a.png").stat().st_size > 10_000


def test_cli_draws_the_library_with_overrides(tmp_path, capsys):
    cfg = _config(tmp_path, ["type: primitives", "preset: paper-hardware"])
    out = tmp_path / "lib.png"
    assert main(["primitives", str(cfg), "--set", "planner.preset=paper-comparison", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "11 primitives (paper-comparison)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "lines, overrides, words",
    [
        (["type: primitives"], ["planner.amplitude_count=4"], "planner.amplitude_count: must be odd"),
        (["type: rrtstar"], [], "planner.type: is 'rrtstar'"),
        (["type: primitives", "speed_m_s: -1"], [], "planner.speed_m_s"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, capsys, lines, overrides, words):
    cfg = _config(tmp_path, lines)
    argv = ["primitives", str(cfg), "--plot", str(tmp_path / "x.png")]
    for o in overrides:
        argv += ["--set", o]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err and str(cfg) in err, err


def test_cli_missing_output_folder(tmp_path, capsys):
    cfg = _config(tmp_path, ["type: primitives"])
    assert main(["primitives", str(cfg), "--plot", str(tmp_path / "nope" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
