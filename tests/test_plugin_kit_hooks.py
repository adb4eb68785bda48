"""Hooks as a checked contract, plugins switched off by name, `mononav plugins` on hooks."""

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from core_helpers import REPO, TOY_SITE, run_cli, write_toy_config
from mononav_core.errors import PluginError
from mononav_core.hooks import HOOK_NAMES, hookimpl, make_plugin_manager
from mononav_core.plugins import PluginRegistry, parse_disabled


def _hook_module(name, **impls):
    mod = types.ModuleType(name)
    for key, fn in impls.items():
        setattr(mod, key, hookimpl(fn))
    return mod


def test_misspelt_hook_is_one_line_naming_the_plugin_and_the_right_hook():
    reg = PluginRegistry([])
    reg.register("hooks", "typo-hooks", _hook_module("typo", mononav_frame_procesed=lambda run, record: None))
    with pytest.raises(PluginError) as err:
        make_plugin_manager(reg)
    msg = str(err.value)
    assert "\n" not in msg
    assert "'typo-hooks'" in msg and "'mononav_frame_procesed'" in msg and "did you mean 'mononav_frame_processed'" in msg


def test_hook_with_arguments_the_spec_lacks_is_refused():
    reg = PluginRegistry([])
    reg.register("hooks", "bad-args", _hook_module("bad", mononav_step=lambda run, record, extra: None))
    with pytest.raises(PluginError, match="'bad-args'.*does not match the mononav hook specs"):
        make_plugin_manager(reg)


def test_correct_hooks_register_and_are_called():
    seen = []
    reg = PluginRegistry([])
    reg.register("hooks", "good", _hook_module("good", mononav_run_end=lambda run, summary: seen.append(summary)))
    pm = make_plugin_manager(reg)
    pm.hook.mononav_run_end(run=None, summary={"a": 1})
    assert seen == [{"a": 1}]
    assert "mononav_frame_processed" in HOOK_NAMES and len(HOOK_NAMES) == 6


def test_disabled_plugins_are_neither_selectable_nor_loaded():
    reg = PluginRegistry([])
    reg.register("hooks", "typo-hooks", _hook_module("typo2", mononav_frame_procesed=lambda run, record: None))
    reg.disabled = parse_disabled("typo-hooks, other")
    make_plugin_manager(reg)  # the broken hook plugin is switched off: no error
    assert reg.names("hooks") == [] and [i.name for i in reg.infos("hooks", include_disabled=True)] == ["typo-hooks"]
    with pytest.raises(PluginError, match="hooks plugin 'typo-hooks'.*is disabled"):
        reg.load("hooks", "typo-hooks")


def test_environment_variable_disables_by_entry_point_or_distribution_name(toy_site):
    by_dist = PluginRegistry(environ={"MONONAV_DISABLE_PLUGINS": "mononav-toy"})
    assert not any(i.distribution == "mononav-toy" for i in by_dist.infos())
    by_name = PluginRegistry(environ={"MONONAV_DISABLE_PLUGINS": "toy-straight,toy-counter"})
    assert "toy-straight" not in by_name.names("planners") and "toy-corridor" in by_name.names("vehicles")
    assert PluginRegistry(environ={}).names("hooks") == sorted(PluginRegistry(environ={}).names("hooks"))
    assert "toy-counter" in PluginRegistry(environ={}).names("hooks")


@pytest.fixture
def typo_site(tmp_path):
    """A second third-party distribution whose hook module misspells a hook."""
    site = tmp_path / "site"
    (site / "mononav_typo-0.1.0.dist-info").mkdir(parents=True)
    (site / "mononav_typo-0.1.0.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: mononav-typo\nVersion: 0.1.0\n")
    (site / "mononav_typo-0.1.0.dist-info" / "entry_points.txt").write_text("[mononav.hooks]\ntypo-hooks = mononav_typo\n")
    (site / "mononav_typo.py").write_text(
        "from mononav_core.hooks import hookimpl\n\n@hookimpl\ndef mononav_frame_procesed(run, record):\n    pass\n")
    return site


def _cli(site, *args, env_extra=None):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(TOY_SITE)]), **(env_extra or {})}
    env.pop("MONONAV_DISABLE_PLUGINS", None) if not env_extra else None
    return subprocess.run([sys.executable, "-m", "mononav_core.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=REPO, env=env, timeout=300)


def test_broken_third_party_hook_blocks_a_run_until_disabled(tmp_path, typo_site):
    config = write_toy_config(tmp_path, output={"dir": str(tmp_path / "runs")})
    res = _cli(typo_site, "run", config)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "typo-hooks" in lines[0] and "mononav-typo" in lines[0] and "mononav_frame_processed" in lines[0]
    res = _cli(typo_site, "run", config, "--disable-plugin", "typo-hooks")
    assert res.returncode == 0, res.stderr
    assert "outcome=" in res.stdout
    res = _cli(typo_site, "run", config, env_extra={"MONONAV_DISABLE_PLUGINS": "mononav-typo"})
    assert res.returncode == 0, res.stderr


def test_disabled_component_is_a_one_line_config_error(tmp_path):
    config = write_toy_config(tmp_path)
    res = run_cli("--disable-plugin", "toy-straight", "config", "check", config)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "toy-straight" in res.stderr and "disabled" in res.stderr


def test_plugins_lists_hooks_of_each_hook_plugin_and_filters_by_kind(typo_site):
    res = _cli(typo_site, "plugins", "--kind", "hooks", "--json")
    assert res.returncode == 0, res.stderr
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert {r["kind"] for r in rows.values()} == {"hooks"}
    assert set(rows["toy-counter"]["hooks"]) == {"mononav_run_start", "mononav_frame_processed", "mononav_plan_computed",
                                                 "mononav_step", "mononav_run_end", "mononav_add_commands"}
    assert rows["typo-hooks"]["hooks"] == ["mononav_frame_procesed"]  # shown as written: the check names it
    checked = {r["name"]: r for r in json.loads(_cli(typo_site, "plugins", "--kind", "hooks", "--json", "--check").stdout)}
    assert checked["toy-counter"]["hooks"] == sorted(rows["toy-counter"]["hooks"])
    res = _cli(typo_site, "plugins", "--kind", "planners", "--disable-plugin", "toy-straight")
    assert "toy-straight" in res.stdout and "disabled" in res.stdout and "toy-counter" not in res.stdout


def test_plugins_into_a_closed_pipe_prints_no_traceback():
    proc = subprocess.Popen([sys.executable, "-m", "mononav_core.cli", "plugins"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=REPO)
    proc.stdout.close()  # as `| head` does once it has its lines
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode == 141  # the write did meet the closed pipe (128 + SIGPIPE, as a shell reports)


def test_load_section_validates_one_section_only(tmp_path, registry):
    from mononav_core.config import load_section
    from mononav_core.errors import ConfigError

    path = write_toy_config(tmp_path, map={"type": "no-such-map"})
    spec = load_section(path, "planner", registry, ["planner={type: toy-straight}"])
    assert spec.name == "toy-straight" and spec.section == "planner"  # the broken map section is not read
    with pytest.raises(ConfigError, match=r"toy.yaml: map.type: unknown maps plugin 'no-such-map'"):
        load_section(path, "map", registry)
    with pytest.raises(ConfigError, match="unknown section 'planer'; did you mean 'planner'"):
        load_section(path, "planer", registry)


def test_third_party_plugin_against_every_installed_map(registry, tmp_path):
    from mononav_core.testing.combinations import combination_params, run_combination

    params = combination_params(registry, fixed={"vehicle": "toy-corridor", "depth": "toy-truth", "planner": "toy-straight"})
    maps = {p.values[0].names["map"] for p in params}
    assert maps == set(registry.names("maps")) and "toy-points" in maps
    toy = next(p.values[0] for p in params if p.values[0].names["map"] == "toy-points")
    summary = run_combination(toy, tmp_path)
    assert summary["replans"] >= 1
    with pytest.raises(ValueError, match="unknown sections"):
        combination_params(registry, fixed={"planer": "x"})


def test_global_flags_anywhere_and_log_level(tmp_path, capsys):
    from mononav_core.cli import main

    assert main(["plugins", "--kind", "hooks", "--log-level", "debug"]) == 0
    assert main(["--log-level", "loud", "plugins"]) == 2
    err = capsys.readouterr().err
    assert "--log-level" in err and "invalid choice: 'loud'" in err and "Traceback" not in err
    # A diagnostic through logging reaches stderr as one "mononav: warning:" line, and is silenced
    # by --log-level error.
    import logging

    from mononav_core.cli import _configure_logging

    _configure_logging("warning")
    logging.getLogger("mononav_core.commands.reconstruct").warning("no un-rotated view")
    assert capsys.readouterr().err.strip() == "mononav: warning: no un-rotated view"
    _configure_logging("error")
    logging.getLogger("mononav_core.commands.reconstruct").warning("hidden")
    assert capsys.readouterr().err == ""
    _configure_logging("warning")


def test_live_run_line_is_a_tqdm_status_line_and_the_switch():
    import io
    from types import SimpleNamespace

    import numpy as np

    from mononav_core.progress import ProgressDisplay, progress_enabled
    from mononav_core.testing.planners import state_at
    from mononav_core.types import Stop

    stream = io.StringIO()
    display = ProgressDisplay(stream)
    run = SimpleNamespace(goal_world_m=np.array([3.0, 4.0, 0.4]), pipeline=SimpleNamespace(frames=12), replans=3)
    display.mononav_plan_computed(run=run, state=state_at(), result=Stop("x"))
    display.mononav_run_end(run=run, summary={})
    text = stream.getvalue()
    assert "frames=  12 replans=   3" in text and "goal  5.00 m" in text and "[stop]" in text and text.endswith("\n")
    assert progress_enabled("on") and not progress_enabled("off")
    assert not progress_enabled("auto", io.StringIO())  # not a terminal
