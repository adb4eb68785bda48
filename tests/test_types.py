"""The type checker (issue 25 item 7): ``mononav_core`` passes mypy with the strict settings in
pyproject.toml's ``[tool.mypy]``, and every first-party component is typed through
``Component[P]`` (its ``self.params`` has the type of its own ``Params`` class).

One mypy run checks both: the core (``files`` in the config) and a module written here that
asserts, for every component the first-party plugin distributions register, that ``params`` is
its ``Params`` class. The plugins themselves are read for their types only (their own code is not
held to the strict settings: ``follow_imports = silent``). The cache lives in the repository's
``.mypy_cache`` (mypy keeps it out of git), so a second run checks only what changed.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIRST_PARTY = ("mononav-depth", "mononav-maps", "mononav-planners", "mononav-vehicles", "mononav-rerun")
GROUPS = ("mononav.depth", "mononav.maps", "mononav.planners", "mononav.recoveries", "mononav.vehicles",
          "mononav.viewers")
PLUGIN_ROOTS = ("depth", "maps", "planners", "vehicles", "viewers")


def first_party_components() -> list[tuple[str, str, type]]:
    """(group, name, class) of every component a first-party plugin distribution registers."""
    out = []
    for group in GROUPS:
        for ep in md.entry_points(group=group):
            if ep.dist is not None and ep.dist.name in FIRST_PARTY:
                out.append((group, ep.name, ep.load()))
    return sorted(out, key=lambda c: (c[0], c[1]))


def params_module(components: list[tuple[str, str, type]]) -> str:
    """Python source asserting (statically) that each class's ``params`` is its ``Params``."""
    imports, checks = ["from typing_extensions import assert_type", ""], []
    for i, (group, name, cls) in enumerate(components):
        params = cls.Params
        assert "." not in cls.__qualname__ and "." not in params.__qualname__, (
            f"{group} {name}: declare Params at module level so it can be imported by name")
        imports += [f"from {cls.__module__} import {cls.__qualname__} as C{i}",
                    f"from {params.__module__} import {params.__qualname__} as P{i}"]
        checks.append(f"def check_{i}(c: C{i}) -> None:  # {group} {name}\n    assert_type(c.params, P{i})\n")
    return "\n".join(imports) + "\n\n\n" + "\n\n".join(checks)


def run_mypy(*paths: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["MYPYPATH"] = os.pathsep.join(str(ROOT / "plugins" / p) for p in PLUGIN_ROOTS)
    return subprocess.run([sys.executable, "-m", "mypy", "mononav_core", *map(str, paths)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)


def test_every_first_party_component_is_found() -> None:
    found = {(g, n) for g, n, _ in first_party_components()}
    assert ("mononav.maps", "tsdf") in found and ("mononav.recoveries", "yaw-scan") in found, found
    assert {g for g, _ in found} == set(GROUPS), found


def test_the_params_module_names_each_component_and_its_params() -> None:
    from mononav_maps.tsdf import TSDFMap, TSDFParams

    text = params_module([("mononav.maps", "tsdf", TSDFMap)])
    assert "import TSDFMap as C0" in text and f"import {TSDFParams.__name__} as P0" in text
    assert "assert_type(c.params, P0)" in text


@pytest.mark.slow
def test_core_is_strictly_typed_and_plugins_use_component_p(tmp_path: Path) -> None:
    checks = tmp_path / "first_party_params.py"
    checks.write_text(params_module(first_party_components()))
    done = run_mypy(checks)
    assert done.returncode == 0, f"mypy found errors:\n{done.stdout}{done.stderr}"
    assert "Success" in done.stdout, done.stdout


@pytest.mark.slow
def test_the_check_fails_for_a_component_without_component_p(tmp_path: Path) -> None:
    """The assertion module is not vacuous: a planner declared as plain ``Planner`` fails it."""
    pkg = tmp_path / "untyped_plugin.py"
    pkg.write_text(
        "from mononav_core.interfaces import Params, Planner\n\n\n"
        "class LooseParams(Params):\n    speed_m_s: float = 0.5\n\n\n"
        "class Loose(Planner):  # type: ignore[type-arg]\n    Params = LooseParams\n")
    checks = tmp_path / "loose_params.py"
    checks.write_text("from typing_extensions import assert_type\n\nfrom untyped_plugin import Loose, LooseParams\n\n\n"
                      "def check(c: Loose) -> None:\n    assert_type(c.params, LooseParams)\n")
    env_path = os.pathsep.join([str(tmp_path)] + [str(ROOT / "plugins" / p) for p in PLUGIN_ROOTS])
    done = subprocess.run([sys.executable, "-m", "mypy", str(checks)], cwd=ROOT, capture_output=True, text=True,
                          env=dict(os.environ, MYPYPATH=env_path), timeout=900)
    assert done.returncode == 1, done.stdout + done.stderr
    assert '[assert-type]' in done.stdout, done.stdout
