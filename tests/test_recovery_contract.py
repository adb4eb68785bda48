"""The recovery contract (mononav_core.testing.recoveries) run on every first-party recovery,
and the suite itself shown to fail a recovery that breaks each promise (issue 25 item 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mononav_core.interfaces import Context, Params, Recovery
from mononav_core.plugins import PluginRegistry
from mononav_core.testing.recoveries import RecoveryContract
from mononav_core.types import Plan, Setpoint

REGISTRY = PluginRegistry()
FIRST_PARTY = [i.name for i in REGISTRY.infos("recoveries") if i.distribution == "mononav-planners"]


def test_the_first_party_recoveries_are_all_here():
    assert FIRST_PARTY == ["back-off", "escape-margin", "yaw-scan"]


class TestFirstPartyRecoveries(RecoveryContract):
    @pytest.fixture(params=FIRST_PARTY)
    def make_recovery(self, request):
        cls = REGISTRY.load("recoveries", request.param)
        return lambda seed=0: cls(cls.Params(), Context(seed=seed))


# -- the suite fails what breaks a promise -------------------------------------------------------
class _Yaw(Recovery):
    """A configurable bad (or good) in-place yaw, to show what the suite refuses."""

    Params = Params
    angle_rad = math.pi / 2
    rate_rad_s = 0.25
    chunked = True  # pieces of at most the limit's duration
    path_offset_m = 0.0
    forever = False

    def attempt(self, request):
        if request.attempt > 0 and not self.forever:
            return None
        lim, state = request.setpoint_limits, request.state
        rate = min(self.rate_rad_s, lim.max_yaw_rate_rad_s) if self.chunked else self.rate_rad_s
        total = self.angle_rad / rate
        n = max(1, math.ceil(total / lim.max_duration_s)) if self.chunked else 1
        sps = (Setpoint(0.0, 0.0, rate, state.height_m, total / n),) * n
        here = np.asarray(state.position_m, float) + [self.path_offset_m, 0.0, 0.0]
        return Plan(sps, np.stack([state.position_m, here]))


def _suite_failures(cls) -> list[str]:
    """Names of the contract tests that fail for ``cls`` (run in process)."""
    suite = RecoveryContract()
    make = lambda seed=0: cls(cls.Params(), Context(seed=seed))  # noqa: E731
    failed = []
    for name, args in [("test_answers_keep_the_limits_and_the_path_rule", ("tight",)),
                       ("test_answers_keep_the_limits_and_the_path_rule", ("vehicle-defaults",)),
                       ("test_gives_up_within_a_blocked_spell", ("vehicle-defaults",)),
                       ("test_it_applies_somewhere", ())]:
        try:
            getattr(suite, name)(make, *args)
        except (AssertionError, pytest.fail.Exception):
            failed.append(f"{name}{list(args)}")
    return failed


def test_the_suite_passes_a_recovery_that_plans_within_the_limits():
    assert _suite_failures(_Yaw) == []


def test_the_suite_fails_one_long_setpoint_over_the_duration_limit():
    """The old docs example: one 6.28 s setpoint, over the 5 s limit."""
    Long = type("Long", (_Yaw,), {"chunked": False, "angle_rad": 2 * math.pi, "rate_rad_s": 1.0})
    assert "test_answers_keep_the_limits_and_the_path_rule['vehicle-defaults']" in _suite_failures(Long)


def test_the_suite_fails_a_rate_over_the_tight_limit():
    Fast = type("Fast", (_Yaw,), {"chunked": False, "angle_rad": 0.2, "rate_rad_s": 1.0})
    assert _suite_failures(Fast) == ["test_answers_keep_the_limits_and_the_path_rule['tight']"]


def test_the_suite_fails_a_path_that_is_not_what_is_flown():
    Off = type("Off", (_Yaw,), {"path_offset_m": 0.1})  # claims to move 10 cm; yaws in place
    failed = _suite_failures(Off)
    assert "test_answers_keep_the_limits_and_the_path_rule['vehicle-defaults']" in failed


def test_the_suite_fails_a_recovery_that_never_gives_up():
    Forever = type("Forever", (_Yaw,), {"forever": True})
    assert _suite_failures(Forever) == ["test_gives_up_within_a_blocked_spell['vehicle-defaults']"]


def test_the_suite_fails_a_recovery_that_never_applies():
    Never = type("Never", (_Yaw,), {"attempt": lambda self, request: None})
    assert _suite_failures(Never) == ["test_it_applies_somewhere[]"]
