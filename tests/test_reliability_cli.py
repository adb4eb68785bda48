"""The command line as hardened as ``run`` (issue 24 N4 N7 N15 N17 N18 N23 N30 N31, issue 26
items 4 and 9): each test fails without its fix."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import types
from pathlib import Path

import pytest

import mononav_fixture
from mononav_core.cli import main
from mononav_core.config import apply_overrides, load_config, resolve_config
from mononav_core.errors import ConfigError, InputError, PluginError
from mononav_core.plugins import PluginRegistry
from reliability_helpers import ORACLE_RUN as RUN_CONFIG, fill_leaving, fly_oracle_run, small_tmpfs

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "configs" / "default.yaml"
FAST = ["--set", "map.type=occupancy", "--set", "retarget.camera=auto"]


def one_line_error(capsys, argv, status=2) -> str:
    got = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert got == status, err
    assert len(err) == 1 and err[0].startswith("mononav: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


# -- issue 26 item 9: config describe, run folder names -------------------------------------------

def test_config_describe_prints_every_key_with_unit_range_and_description(capsys):
    assert main(["config", "describe", str(DEFAULT)]) == 0
    text = capsys.readouterr().out
    assert "run.goal_tolerance_m = 1.0  [m; > 0]\n    Goal reached within this distance" in text
    assert "run.setpoint_limits = stop  [one of stop|clamp]" in text
    assert "planner.type = " in text and "output.dir = " in text
    assert main(["config", "show", "--describe", str(DEFAULT), "--set", "run.max_time_s=7"]) == 0
    shown = capsys.readouterr().out
    assert "run.max_time_s = 7.0  [s; > 0]\n    Time limit on the vehicle clock." in shown
    # every key of the YAML dump is described
    assert main(["config", "show", str(DEFAULT)]) == 0
    import yaml

    dumped = yaml.safe_load(capsys.readouterr().out)
    for key in dumped["run"]:
        assert f"run.{key} = " in shown or f"run.{key}:" in shown, key


def test_run_folder_names_say_what_ran(tmp_path):
    from mononav_core.output_folders import run_folder_name
    from mononav_core.runner import new_run_dir

    config = load_config(DEFAULT, PluginRegistry(), [f"output.dir={tmp_path}"])
    folder = new_run_dir(config, ["planner.min_clearance_m=0.3", "depth={type: multiview}"])
    assert folder.parent == tmp_path and folder.is_dir()
    assert folder.name.endswith("-default+planner.min_clearance_m=0.3+depth=multiview"), folder.name
    assert new_run_dir(config, [], "my flight").name.endswith("-my_flight")
    # where it was written is not what flew
    assert run_folder_name(str(DEFAULT), [f"output.dir={tmp_path}", "output.plot=false", "seed=4"]) == "default+seed=4"
    assert new_run_dir(config).name.endswith("-default")
    # hostile values stay one short component inside output.dir, and two long runs never read the same
    for hostile in ("../../etc/x", "a/b\nc", "/" * 300, "é" * 200):
        name = run_folder_name(str(DEFAULT), [f"vehicle.world.family={hostile}"])
        assert "/" not in name and "\n" not in name and not name.startswith(".") and len(name) <= 80, name
    long_a = run_folder_name(str(DEFAULT), [f"vehicle.world.mesh_path={'a' * 100}1"])
    long_b = run_folder_name(str(DEFAULT), [f"vehicle.world.mesh_path={'a' * 100}2"])
    assert long_a != long_b and len(long_a) <= 80


# -- N18: --set duplicates ----------------------------------------------------------------------

def test_set_refuses_a_key_given_twice(capsys):
    with pytest.raises(ConfigError, match="given twice"):
        apply_overrides({}, ["planner.min_clearance_m=0.3", "planner.min_clearance_m=0.4"])
    with pytest.raises(ConfigError, match="replaces the whole of planner"):
        apply_overrides({}, ["planner.min_clearance_m=0.3", "planner={type: primitives}"])
    assert apply_overrides({}, ["planner={type: primitives}", "planner.min_clearance_m=0.3"]) == {
        "planner": {"type": "primitives", "min_clearance_m": 0.3}}
    err = one_line_error(capsys, ["config", "check", str(DEFAULT), "--set", "run.max_time_s=5",
                                  "--set", "run.max_time_s=6"])
    assert "run.max_time_s: given twice" in err
    err = one_line_error(capsys, ["config", "check", str(DEFAULT), "--set", "depth={type: oracle, type: multiview}"])
    assert "duplicate key 'type'" in err


# -- N17: non-finite plugin parameters ----------------------------------------------------------

@pytest.mark.parametrize("override, key", [
    ("recoveries=[{type: back-off, min_distance_m: .inf}]", "recoveries[0].min_distance_m"),
    ("recoveries=[{type: escape-margin, margin_m: 'inf'}]", "recoveries[0].margin_m"),
    ("recoveries=[{type: yaw-scan, body_radius_m: .inf}]", "recoveries[0].body_radius_m"),
])
def test_plugin_parameters_refuse_non_finite_numbers(override, key, capsys):
    err = one_line_error(capsys, ["config", "check", str(DEFAULT), "--set", override])
    assert f"{key}: expected a finite number" in err, err


# -- N23: a fault naming a missing method --------------------------------------------------------

def test_config_check_catches_a_fault_on_a_missing_method(capsys):
    err = one_line_error(capsys, ["config", "check", str(DEFAULT), "--set",
                                  "faults=[{target: depth, kind: raise, method: estimat}]"])
    assert "faults[0].method: the depth plugin 'oracle' has no method 'estimat'; did you mean 'estimate'?" in err
    assert main(["config", "check", str(DEFAULT), "--set", "faults=[{target: vehicle, kind: hang, method: apply}]"]) == 0


# -- N15 / issue 24 item 6: two distributions, one name --------------------------------------------

class _Dist:
    def __init__(self, name):
        self.metadata, self.version = {"Name": name}, "9.9"


def _ep(name, value, dist, group="mononav.planners"):
    import importlib

    def load():
        module, attr = value.split(":")
        return getattr(importlib.import_module(module), attr)

    return types.SimpleNamespace(name=name, value=value, group=group, dist=_Dist(dist), load=load)


def test_a_second_distribution_claiming_a_name_is_refused_naming_both():
    eps = [_ep("primitives", "mononav_planners.primitives:MotionPrimitivePlanner", "mononav-planners"),
           _ep("primitives", "mononav_planners.horizon:HorizonPlanner", "mononav-evil")]
    registry = PluginRegistry(entry_points=eps)
    with pytest.raises(PluginError) as caught:
        registry.load("planners", "primitives")
    line = str(caught.value)
    assert "claimed by two distributions" in line and "mononav-planners" in line and "mononav-evil" in line
    assert "--disable-plugin" in line and "\n" not in line
    # the user chooses by disabling one distribution; the other then loads
    chosen = PluginRegistry(entry_points=eps, disabled=["mononav-evil"])
    assert chosen.info("planners", "primitives").distribution == "mononav-planners"
    assert chosen.load("planners", "primitives").__name__ == "MotionPrimitivePlanner"
    # one distribution seen twice (installed in two places) is no conflict
    twice = PluginRegistry(entry_points=eps[:1] * 2)
    assert twice.load("planners", "primitives").__name__ == "MotionPrimitivePlanner"


# -- N30: new-plugin names -------------------------------------------------------------------------

@pytest.mark.parametrize("name, why", [
    ("core", "reserved"),
    ("depth", "already installed"),          # mononav_depth: would shadow the depth plugins
    ("planners", "already installed"),
    ("a" * 300, "300 characters, at most 40"),  # shortened in the line; nothing written
    ("x" * 41, "at most 40"),
    ("Bad_Name", "expected lowercase"),
    ("9lives", "expected lowercase"),
    ("primitives", "a planners plugin of that name is already installed"),
])
def test_new_plugin_refuses_names_that_cannot_work(name, why, tmp_path, capsys):
    out = tmp_path / "plugin"
    err = one_line_error(capsys, ["new-plugin", "planners", name, "--output", str(out)])
    assert why in err, err
    assert len(err) < 300
    assert not out.exists()


# -- N4: --overwrite deletes only run artefacts ------------------------------------------------------

def _user_folder(folder: Path, with_run: bool) -> None:
    folder.mkdir()
    (folder / "notes").mkdir()
    (folder / "notes" / "todo.md").write_text("mine\n")
    (folder / "maps.txt").write_text("my list of maps\n")
    (folder / "mapping").mkdir()
    (folder / "recording").mkdir()
    (folder / "recording" / "take1.txt").write_text("mine\n")
    (folder / "config.yaml").write_text("# my own config\n")
    if with_run:
        (folder / "summary.json").write_text(json.dumps({"outcome": "goal_reached"}))
        for name in ("map", "map_occupied.ply", "map.bt", "steps.csv", "top_down.png"):
            (folder / name).write_text("old run\n")


def test_overwrite_refuses_a_folder_that_holds_no_run(tmp_path):
    from mononav_core.recorder import claim_run_folder

    folder = tmp_path / "mine"
    _user_folder(folder, with_run=False)
    before = sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))
    with pytest.raises(InputError, match="holds config.yaml, recording but no run"):
        claim_run_folder(folder, overwrite=True)
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) == before


def test_overwrite_of_a_run_folder_removes_only_the_runs_files(tmp_path):
    from mononav_core.recorder import claim_run_folder

    folder = tmp_path / "run"
    _user_folder(folder, with_run=True)
    claim_run_folder(folder, overwrite=True)
    left = sorted(p.name for p in folder.iterdir())
    assert left == ["mapping", "maps.txt", "notes"], left
    assert (folder / "notes" / "todo.md").read_text() == "mine\n"


def test_reconstruct_overwrite_refuses_a_folder_it_did_not_write(tmp_path, capsys):
    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=2)
    out = tmp_path / "out"
    out.mkdir()
    (out / "config.yaml").write_text("# mine\n")
    err = one_line_error(capsys, ["reconstruct", str(rec), "--use-recorded-depth", "--output", str(out), "--overwrite", *FAST])
    assert "is not an output folder of mononav reconstruct" in err
    assert (out / "config.yaml").read_text() == "# mine\n"


# -- N7: a full disk during reconstruct ----------------------------------------------------------------

def _check_full_disk_reconstruct(capsys, rec, out):
    err = one_line_error(capsys, ["reconstruct", str(rec), "--use-recorded-depth", "--output", str(out), *FAST], status=1)
    assert "No space left on device" in err and f"{out}/" in err, err  # names the file being written
    assert not (out / "reconstruct.json").exists()  # nothing torn is listed as good
    leftovers = [p.name for p in out.rglob("*")] if out.exists() else []
    assert not [n for n in leftovers if ".tmp" in n], leftovers


def test_a_full_disk_during_reconstruct_is_one_line(tmp_path, capsys, monkeypatch):
    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=4)
    with small_tmpfs(tmp_path / "disk", "256k", skip=False) as disk:
        if disk is not None:  # a real full disk (tmpfs): room for the first few small files only
            fill_leaving(disk, 24 * 1024)
            _check_full_disk_reconstruct(capsys, rec, disk / "out")
            return
    # No tmpfs here (not root): every write of the outputs' temporary files fails as a full disk would.
    import mononav_core.atomic as atomic

    real = atomic.atomic_path

    @contextlib.contextmanager
    def full(path):
        with real(path) as tmp:
            if Path(path).name != ".mononav-outputs.json":
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))
            yield tmp

    monkeypatch.setattr(atomic, "atomic_path", full)
    _check_full_disk_reconstruct(capsys, rec, tmp_path / "out")


# -- issue 26 item 4 + N31: replay of a default-config (oracle) run --------------------------------------

@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("oracle")
    summary = fly_oracle_run(root / "run")
    assert summary["frames"] >= 4 and summary["artifacts"].get("map"), summary
    return root / "run"


def test_replay_of_an_oracle_run_gives_the_fix_and_leaves_nothing(oracle_run, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    err = one_line_error(capsys, ["replay", str(oracle_run), "--no-video", "--max-frames", "3"])
    assert "requires ground_truth" in err and "--set 'depth={type: multiview}'" in err, err
    assert not (oracle_run / "replay").exists()
    runs = tmp_path / "runs"
    assert not runs.exists() or not any(runs.iterdir()), list(runs.iterdir())  # no empty replay folder
    err = one_line_error(capsys, ["replay", str(oracle_run), "--final-map", "--no-draw", "--max-frames", "3"])
    assert "add --use-run-map" in err, err
    assert not runs.exists() or not any(runs.iterdir())
    # the hint works as written
    assert main(["replay", str(oracle_run), "--final-map", "--use-run-map", "--no-draw", "--max-frames", "3"]) == 0, \
        capsys.readouterr().err


# -- issue 25 item 4: one hook check for every hook plugin; plugin commands -------------------------

class _Misspelt:
    from mononav_core.hooks import hookimpl

    @hookimpl
    def mononav_run_ended(self, run, summary):  # no such hook: would never be called
        pass


def test_an_extra_hook_plugin_with_a_misspelt_hook_is_refused_before_anything_is_written(tmp_path):
    from mononav_core.runner import execute_run

    registry = PluginRegistry()
    config = resolve_config(RUN_CONFIG, registry, source="<sim>", config_dir=tmp_path)
    with pytest.raises(PluginError, match="implements 'mononav_run_ended', which is not a mononav hook; did you mean "
                                          "'mononav_run_end'"):
        execute_run(config, registry, tmp_path / "run", extra_plugins=[_Misspelt()], load_installed_hooks=False)
    assert not (tmp_path / "run").exists()


def _registry_with(monkeypatch, *plugins):
    """``mononav`` in this process sees the installed plugins plus ``plugins`` (hook plugins)."""
    import mononav_core.cli as cli
    from mononav_core.plugins import parse_disabled

    def fake(args=None):
        reg = PluginRegistry(disabled=parse_disabled(os.environ.get("MONONAV_DISABLE_PLUGINS"),
                                                     *(getattr(args, "disable_plugin", None) or [])))
        for name, plugin in plugins:
            reg.register("hooks", name, plugin, distribution=f"mononav-{name}")
        return reg

    monkeypatch.setattr(cli, "plugin_registry", fake)


class _Hello:
    from mononav_core.hooks import hookimpl

    @hookimpl
    def mononav_add_commands(self, subparsers, registry):
        def run(args):
            print("planners:", ",".join(args.registry.names("planners")), "shout:", args.shout)
            return 0

        parser = subparsers.add("hello", help="say hello", run=run)
        parser.add_argument("--shout", action="store_true")


class _Clash:
    from mononav_core.hooks import hookimpl

    @hookimpl
    def mononav_add_commands(self, subparsers, registry):
        subparsers.add("run", help="a second run", run=lambda args: 0)


def test_plugin_commands_use_the_stable_api_and_obey_disable_plugin(monkeypatch, capsys):
    _registry_with(monkeypatch, ("hello-cli", _Hello()))
    assert main(["hello", "--shout"]) == 0
    out = capsys.readouterr().out
    assert "horizon" in out and "shout: True" in out
    # --disable-plugin reaches the command's registry ...
    assert main(["--disable-plugin", "horizon", "hello"]) == 0
    assert "horizon" not in capsys.readouterr().out
    # ... and a disabled hook plugin's commands do not exist
    with pytest.raises(SystemExit) as stopped:  # argparse's own one-line usage error
        main(["--disable-plugin", "hello-cli", "hello"])
    assert stopped.value.code == 2 and "invalid choice: 'hello'" in capsys.readouterr().err


def test_a_plugin_command_that_clashes_is_one_line_naming_the_plugin(monkeypatch, capsys):
    _registry_with(monkeypatch, ("clash-cli", _Clash()), ("hello-cli", _Hello()))
    assert main(["hello"]) == 0  # the other plugin's commands stay usable
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hook plugin 'clash-cli' (mononav-clash-cli): command 'run' already belongs to mononav" in err[0]


def test_core_commands_use_the_public_registry_function():
    for path in sorted((ROOT / "mononav_core" / "commands").glob("*.py")):
        text = path.read_text()
        assert "cli import _registry" not in text and "cli._registry" not in text, path.name
    cli_text = (ROOT / "mononav_core" / "cli.py").read_text()
    assert "parser._actions" not in cli_text and "argparse._SubParsersAction" not in cli_text
