"""Plugin discovery through real entry points (the toy third-party distribution)."""

import json
import subprocess
import sys

import pytest

from core_helpers import REPO, TOY_SITE, run_cli, write_toy_config
from mononav_core.config import load_config
from mononav_core.errors import ConfigError, PluginError
from mononav_core.interfaces import Planner
from mononav_core.plugins import PluginRegistry


def test_third_party_plugins_are_listed_with_their_distribution():
    res = run_cli("plugins", "--json")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    toy = {(r["kind"], r["name"]): r for r in rows if r["distribution"] == "mononav-toy"}
    assert set(toy) >= {("vehicles", "toy-corridor"), ("depth", "toy-truth"), ("maps", "toy-points"),
                        ("planners", "toy-straight"), ("hooks", "toy-counter")}
    assert all({"kind", "name", "distribution", "version"} <= set(r) for r in rows)
    assert toy[("planners", "toy-straight")]["version"] == "0.1.0"


def test_listing_imports_no_plugin_module():
    code = (
        "import sys; from mononav_core.cli import main; main(['plugins', '--json']);"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('torch', 'transformers', 'open3d', 'ompl', 'cflib', 'mononav_toy') or "
        "(m.split('.')[0].startswith('mononav_') and m.count('.') >= 1 and not m.startswith('mononav_core')));"
        "print('IMPORTED', bad, file=sys.stderr); sys.exit(1 if bad else 0)"
    )
    env_path = str(TOY_SITE)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         env={**__import__("os").environ, "PYTHONPATH": env_path}, timeout=120)
    assert res.returncode == 0, res.stderr


def test_broken_plugin_is_reported_not_skipped(registry):
    res = run_cli("plugins", "--json", "--check")
    row = next(r for r in json.loads(res.stdout) if r["name"] == "toy-broken")
    assert row["status"] == "broken" and "mononav-toy" in row["problem"] and "toy-broken" in row["problem"]
    with pytest.raises(PluginError, match="toy-broken.*mononav-toy.*failed to import"):
        registry.load("depth", "toy-broken")


def test_selecting_a_broken_plugin_is_a_config_error(tmp_path, registry):
    with pytest.raises(ConfigError, match="depth.type.*mononav-toy.*ImportError"):
        load_config(write_toy_config(tmp_path, depth={"type": "toy-broken"}), registry)


def test_wrong_base_class_is_rejected(registry):
    # A class registered in process is held to the same contract as an entry point...
    with pytest.raises(PluginError, match="'not-a-planner'.*not a subclass of mononav_core.interfaces.Planner"):
        registry.register("planners", "not-a-planner", dict)
    assert "not-a-planner" not in registry.names("planners")
    # ...which is checked at load time:
    from importlib.metadata import EntryPoint

    ep = EntryPoint(name="liar", value="collections:OrderedDict", group="mononav.planners")
    reg = PluginRegistry([ep])
    with pytest.raises(PluginError, match="not a subclass of mononav_core.interfaces.Planner"):
        reg.load("planners", "liar")


def test_hook_plugin_adds_a_cli_command():
    res = run_cli("toy-hello")
    assert res.returncode == 0, res.stderr
    assert "hello from mononav-toy" in res.stdout


def test_registries_are_independent():
    a = PluginRegistry([])
    b = PluginRegistry([])
    a.register("planners", "mine", Planner)
    assert "mine" in a.names("planners") and "mine" not in b.names("planners")
