"""Inputs are read-only to every command (issue 26 item 3).

A dataset and a finished run folder are made read-only (no write bits; the test also runs as
root, who could write anyway, so every file's bytes, mtime and the listing are compared before
and after) and every offline command runs on them with its default outputs: ``reconstruct``,
``replay``, ``eval-depth``, ``export`` and ``view``. Outputs go to ``runs/`` (or ``--output``),
never into the input; an ``--output`` inside an input is refused in one line.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

import pytest

import mononav_fixture
from mononav_core.cli import main
from reliability_helpers import fly_oracle_run

pytest.importorskip("mononav_vehicles.dataset", reason="mononav-vehicles is not installed")

FAST = ["--set", "map.type=occupancy", "--set", "retarget.camera=auto"]


def snapshot(root: Path) -> dict:
    """Every entry under ``root``: kind, mode, mtime and (files) size and content hash."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in sorted(dirnames) + sorted(filenames):
            p = Path(dirpath) / name
            st = p.lstat()
            entry = (stat.S_IFMT(st.st_mode), st.st_mtime_ns)
            if p.is_file():
                entry += (st.st_size, hashlib.sha256(p.read_bytes()).hexdigest())
            out[str(p.relative_to(root))] = entry
    st = root.stat()
    out["."] = (st.st_mtime_ns,)
    return out


def _chmod_tree(root: Path, read_only: bool) -> None:
    for dirpath, dirnames, filenames in os.walk(root):
        for name in filenames:
            os.chmod(Path(dirpath) / name, 0o444 if read_only else 0o644)
        os.chmod(dirpath, 0o555 if read_only else 0o755)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A MonoNav dataset (4 frames with depth), read-only for the module."""
    folder = tmp_path_factory.mktemp("inputs") / "flight"
    mononav_fixture.write_sample(folder, n=4)
    _chmod_tree(folder, True)
    yield folder
    _chmod_tree(folder, False)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished simulator run folder (recorded views), read-only for the module."""
    root = tmp_path_factory.mktemp("runs")
    summary = fly_oracle_run(root / "run", record_views=True)
    assert summary["frames"] >= 4, summary
    _chmod_tree(root / "run", True)
    yield root / "run"
    _chmod_tree(root / "run", False)


@pytest.fixture
def inputs(request, dataset):
    """(dataset, run folder); the run is flown only for the tests that use it."""
    name = request.node.callspec.params.get("name", "") if hasattr(request.node, "callspec") else ""
    where = request.node.callspec.params.get("where", "") if hasattr(request.node, "callspec") else ""
    needs_run = " run" in name or where.startswith("run")
    return dataset, (request.getfixturevalue("run") if needs_run else None)


@pytest.fixture
def work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _outputs_line(capsys) -> Path:
    out = capsys.readouterr().out
    line = [l for l in out.splitlines() if l.startswith("outputs: ")]
    assert line, out
    return Path(line[-1].removeprefix("outputs: "))


COMMANDS = {
    "reconstruct dataset": lambda d, r, w: ["reconstruct", str(d), "--use-recorded-depth", *FAST],
    "reconstruct run": lambda d, r, w: ["reconstruct", str(r), "--use-recorded-depth", "--max-frames", "4", *FAST],
    "replay dataset": lambda d, r, w: ["replay", str(d), "--use-recorded-depth", "--no-video", *FAST],
    "replay run": lambda d, r, w: ["replay", str(r), "--use-recorded-depth", "--no-video", "--max-frames", "4"],
    "replay run final map": lambda d, r, w: ["replay", str(r), "--final-map", "--use-run-map", "--no-draw",
                                             "--max-frames", "4"],
    "export run": lambda d, r, w: ["export", str(r), "--output", str(w / "run.mcap")],
    "view run": lambda d, r, w: ["view", str(r), "--mode", "save", "--output", str(w / "run.rrd")],
    "view dataset": lambda d, r, w: ["view", str(d), "--mode", "save"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_leaves_its_inputs_untouched(name, inputs, work, capsys):
    dataset, run = inputs
    before = {"dataset": snapshot(dataset), "run": snapshot(run) if run else None}
    args = COMMANDS[name](dataset, run, work)
    if args[0] == "view":
        pytest.importorskip("rerun", reason="the rerun viewer is not installed")
    status = main(args)
    assert status == 0, capsys.readouterr().err
    if args[0] in ("reconstruct", "replay"):
        out = _outputs_line(capsys)
        assert out.resolve().parent == (work / "runs").resolve() and out.is_dir()  # default: a new folder in ./runs
        assert out.name.split("-", 2)[2].startswith(f"{args[0]}-")
    assert {"dataset": snapshot(dataset), "run": snapshot(run) if run else None} == before


def test_eval_depth_on_a_read_only_dataset(inputs, work, capsys):
    dataset, run = inputs
    before = snapshot(dataset)
    (work / "eval.yaml").write_text(
        f"vehicle: {{type: dataset, path: {json.dumps(str(dataset))}, images: kinect}}\n"
        "depth: {type: oracle, noise: none}\nmap: {type: occupancy}\nplanner: {type: primitives}\n"
        "retarget: {camera: auto}\n")
    assert main(["eval-depth", str(work / "eval.yaml"), "--json"]) == 0, capsys.readouterr().err
    report = json.loads(capsys.readouterr().out)
    assert report
    assert snapshot(dataset) == before


@pytest.mark.parametrize("where", ["dataset", "dataset/sub", "run", "run/recording"])
def test_an_output_inside_an_input_is_refused_in_one_line(where, inputs, work, capsys):
    dataset, run = inputs
    base = {"dataset": dataset, "run": run}[where.split("/")[0]]
    target = base.joinpath(*where.split("/")[1:])
    before = snapshot(base)
    for command in ("reconstruct", "replay"):
        source = run if where.startswith("run") else dataset
        status = main([command, str(source), "--use-recorded-depth", "--output", str(target), "--overwrite", *FAST])
        err = capsys.readouterr().err.strip().splitlines()
        assert status == 2 and len(err) == 1, err
        assert "lies inside the input" in err[0] and "read-only" in err[0], err
    assert snapshot(base) == before


def test_the_derived_folders_are_a_dataset_of_their_own(inputs, work, capsys):
    """Without writing into the input, reconstruct's output replays over the depth it wrote."""
    dataset, _ = inputs
    assert main(["reconstruct", str(dataset), "--use-recorded-depth", *FAST]) == 0, capsys.readouterr().err
    out = _outputs_line(capsys)
    for name in ("crazyflie-rgb-images", "crazyflie-poses", "intrinsics.json", "kinect-depth-images"):
        assert (out / name).exists(), name
    assert main(["replay", str(out), "--use-recorded-depth", "--no-draw", *FAST]) == 0, capsys.readouterr().err
    replayed = _outputs_line(capsys)
    assert json.loads((replayed / "replay.json").read_text())["steps"] == 4
