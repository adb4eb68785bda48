"""Every installed plugin combination flies a short episode and keeps the run invariants.

Combinations are built from the plugins installed in this environment (entry points), so a
third-party plugin installed next to ours is covered too; the helper is the one a third party
uses for its own plugin (``mononav_core.testing.combinations``): a plugin says why it cannot
take part (``combination_test_params`` returning a reason) and combinations whose requirements
the vehicle does not provide are skipped with that reason.
"""

from __future__ import annotations

import pytest

from mononav_core.testing.combinations import combination_params, run_combination


@pytest.mark.slow
@pytest.mark.parametrize("combo", combination_params())
def test_combination_episode(combo, tmp_path):
    run_combination(combo, tmp_path)
