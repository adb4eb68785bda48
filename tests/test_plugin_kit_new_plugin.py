"""`mononav new-plugin` writes distributions that install, pass their own contract tests, are
discovered through their entry points, and fly with the installed plugins."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from core_helpers import REPO, TOY_SITE, write_toy_config
from mononav_core.cli import main

KINDS = ("planners", "depth", "maps", "vehicles", "recoveries", "viewers", "hooks")


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    root = tmp_path_factory.mktemp("new-plugin")
    site = root / "site"
    for kind in KINDS:
        assert main(["new-plugin", kind, f"kit-{kind}", "--output", str(root / f"mononav-kit-{kind}")]) == 0
        # Installed into a folder of its own: the environment running the tests stays untouched.
        res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                              "--target", str(site), str(root / f"mononav-kit-{kind}")],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(TOY_SITE)])}
    env.pop("MONONAV_DISABLE_PLUGINS", None)
    return root, env


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_generated_distribution_passes_its_own_tests(generated, kind):
    root, env = generated
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
                         cwd=root / f"mononav-kit-{kind}", env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert " passed" in res.stdout and "failed" not in res.stdout


@pytest.mark.slow
def test_generated_plugins_are_discovered_and_fly(generated, tmp_path):
    _, env = generated
    listing = subprocess.run([sys.executable, "-m", "mononav_core.cli", "plugins", "--json"], env=env, cwd=REPO,
                             capture_output=True, text=True, timeout=120)
    rows = {(r["kind"], r["name"]): r for r in json.loads(listing.stdout)}
    for kind in KINDS:
        assert rows[(kind, f"kit-{kind}")]["distribution"] == f"mononav-kit-{kind}"
    assert rows[("hooks", "kit-hooks")]["hooks"] == ["mononav_frame_processed", "mononav_plan_computed",
                                                    "mononav_run_end", "mononav_run_start", "mononav_step"]
    config = write_toy_config(tmp_path, planner={"type": "kit-planners"}, output={"dir": str(tmp_path / "runs")})
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "mononav_core.cli", "run", str(config), "--output", str(out)],
                         env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["replans"] >= 1 and summary["collisions"] == 0
    counts = summary["extras"]["kit-hooks"]["mononav_kit_hooks_counts"]
    with open(out / "steps.csv") as f:
        steps_logged = sum(1 for _ in f) - 1  # every flown setpoint, the final hover and landing included
    assert counts["steps"] == steps_logged and counts["frames"] == summary["frames"]
    assert counts["plans"] + counts["stops"] == summary["replans"]


@pytest.mark.slow
def test_a_flight_of_template_components_only(generated, tmp_path):
    """Vehicle, depth, map, planner, recovery and viewer all from `mononav new-plugin`: the
    kinematic vehicle over its checkered floor, seen by the floor-depth estimator, flies to a
    goal 3 m ahead; the viewer's files land in the run folder."""
    _, env = generated
    config = write_toy_config(tmp_path, vehicle={"type": "kit-vehicles"}, depth={"type": "kit-depth"},
                              map={"type": "kit-maps"}, planner={"type": "kit-planners"},
                              recoveries=[{"type": "kit-recoveries"}], viewer={"type": "kit-viewers"},
                              run={"goal_m": [3.0, 0.0, 0.4], "max_time_s": 20, "warm_start_plans": 1},
                              output={"dir": str(tmp_path / "runs")})
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "mononav_core.cli", "run", str(config), "--output", str(out)],
                         env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "goal_reached", summary["reason"]
    assert summary["plugins"]["recoveries"] == ["kit-recoveries"]
    assert summary["extras"]["viewer-kit-viewers"]["mononav_kit_viewers_rows"] == summary["steps"] + 2
    assert (out / "kit-viewers-trace.csv").exists() and (out / "kit-viewers-top-down.svg").exists()


def test_new_plugin_refuses_bad_input(tmp_path, capsys):
    assert main(["new-plugin", "map", "x", "--output", str(tmp_path / "a")]) == 2
    assert "KIND 'map': expected one of depth, hooks, maps, planners, recoveries, vehicles, viewers" in capsys.readouterr().err
    assert main(["new-plugin", "planners", "Bad_Name", "--output", str(tmp_path / "b")]) == 2
    assert "NAME 'Bad_Name'" in capsys.readouterr().err
    (tmp_path / "c").mkdir()
    assert main(["new-plugin", "planners", "ok", "--output", str(tmp_path / "c")]) == 2
    assert "already exists" in capsys.readouterr().err
