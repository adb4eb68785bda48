"""The measured true clearance is ``min_true_clearance_m`` (issue 25 item 6); older files still read."""

from __future__ import annotations

import pytest

from mononav_core.bench.report import group_stats
from mononav_core.summary import RunSummary, read_summary_key


def test_the_summary_names_the_measurement_and_reads_the_old_name():
    assert "min_true_clearance_m" in RunSummary.field_names() and "min_clearance_m" not in RunSummary.field_names()
    assert read_summary_key({"min_true_clearance_m": 0.3}, "min_true_clearance_m") == 0.3
    assert read_summary_key({"min_clearance_m": 0.39}, "min_true_clearance_m") == 0.39  # a summary.json from before
    assert read_summary_key({}, "min_true_clearance_m", "none") == "none"


@pytest.mark.parametrize("key", ["min_true_clearance_m", "min_clearance_m"])
def test_bench_reports_read_new_and_old_episode_rows(key):
    rows = [{"outcome": "goal_reached", "summary": {"outcome": "goal_reached", key: c}} for c in (0.3, 0.5)]
    assert group_stats(rows)["clearance_m"] == {"mean": pytest.approx(0.4), "min": 0.3}
