"""Shared fixtures of the core tests."""

from __future__ import annotations

import importlib
import sys

import pytest

from core_helpers import TOY_SITE


@pytest.fixture
def toy_site(monkeypatch):
    """Put the third-party toy distribution on sys.path, as an installed distribution would be."""
    monkeypatch.syspath_prepend(str(TOY_SITE))
    importlib.invalidate_caches()
    yield TOY_SITE
    for name in [m for m in sys.modules if m == "mononav_toy" or m.startswith("mononav_toy.")]:
        del sys.modules[name]


@pytest.fixture
def registry(toy_site):
    from mononav_core.plugins import PluginRegistry

    return PluginRegistry()
