"""The plugin API is a contract: first-party plugins import only the documented public names of
the core (docs/plugins.md, "What a plugin may import"), and the core imports no plugin."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from core_helpers import REPO

# docs/plugins.md lists these; a name is public when it is in the module's __all__.
PUBLIC_MODULES = (
    "mononav_core.interfaces", "mononav_core.types", "mononav_core.errors", "mononav_core.outcomes",
    "mononav_core.depth_envelope",
    "mononav_core.camera", "mononav_core.retarget", "mononav_core.frames", "mononav_core.geometry", "mononav_core.hooks",
    "mononav_core.plugins", "mononav_core.config", "mononav_core.suggest", "mononav_core.progress",
    "mononav_core.metrics", "mononav_core.depth_metrics", "mononav_core.plyio", "mononav_core.open3d_loader",
    "mononav_core.atomic", "mononav_core.output_folders", "mononav_core.episode.provenance", "mononav_core.datasets", "mononav_core.datasets.recording",
    "mononav_core.datasets.mononav", "mononav_core.datasets.tum", "mononav_core.datasets.rosbag", "mononav_core.cli",
    "mononav_core.testing.depth", "mononav_core.testing.maps", "mononav_core.testing.planners",
    "mononav_core.testing.vehicles", "mononav_core.testing.fakes", "mononav_core.testing.combinations",
)


def _imports(path: Path):
    """(module, name or None, line) of every import in a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:
                yield node.module, alias.name, node.lineno


def _plugin_sources():
    return sorted(p for p in (REPO / "plugins").glob("*/mononav_*/**/*.py") if "egg-info" not in str(p))


def test_public_modules_declare_all():
    for name in PUBLIC_MODULES:
        try:
            module = importlib.import_module(name)
        except ImportError as exc:  # an optional module missing is a failure: it is documented
            pytest.fail(f"{name}: {exc}")
        assert isinstance(getattr(module, "__all__", None), list), f"{name} has no __all__"
        missing = [n for n in module.__all__ if not hasattr(module, n)]
        assert not missing, f"{name}.__all__ names what it lacks: {missing}"


def test_first_party_plugins_import_only_the_public_api():
    exports = {name: set(importlib.import_module(name).__all__) for name in PUBLIC_MODULES}
    problems = []
    for path in _plugin_sources():
        for module, name, line in _imports(path):
            if module != "mononav_core" and not module.startswith("mononav_core."):
                continue
            where = f"{path.relative_to(REPO)}:{line}"
            if module not in exports:
                if name is None or f"{module}.{name}" not in exports:  # `from mononav_core.testing import depth`
                    problems.append(f"{where}: {module} is not a public module")
            elif name is not None and name not in exports[module]:
                problems.append(f"{where}: {module}.{name} is not public (not in its __all__)")
    assert not problems, "\n".join(problems)


def test_core_imports_no_plugin_distribution():
    problems = []
    for path in sorted((REPO / "mononav_core").rglob("*.py")):
        for module, _, line in _imports(path):
            top = module.split(".")[0]
            if top.startswith("mononav") and top != "mononav_core":
                problems.append(f"{path.relative_to(REPO)}:{line}: imports {module}")
    assert not problems, "\n".join(problems)
