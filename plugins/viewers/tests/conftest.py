"""Fixtures of the mononav-rerun tests."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def rerun_analytics_off(monkeypatch):
    """Rerun's analytics stay off in these tests: its pipeline is disabled whenever ``CI`` is set
    (re_analytics' native pipeline checks the variable), for the SDK in this process and for
    every ``python -m rerun`` child. A user's own choice is ``rerun analytics disable|enable``."""
    monkeypatch.setenv("CI", "1")
    monkeypatch.delenv("FORCE_RERUN_ANALYTICS", raising=False)
