"""configs/sim-multiview.yaml flies on from its first near readings with the collision monitor on.

Wrong matches that pass every per-pixel test (small islands of near depth) used to stop the
monitor within the first metre of every flight ("depth conflict 0.00 m along the path"); the
region-size test (``min_region_px``) is what keeps them out.
"""

import json
from pathlib import Path

import pytest

from mononav_core.config import load_config
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "sim-multiview.yaml"


@pytest.mark.skipif(not CONFIG.exists(), reason="needs the repository's configs/ (not installed with the plugin)")
def test_sim_multiview_flies_past_its_first_metre_with_the_monitor_on(tmp_path):
    registry = PluginRegistry()
    config = load_config(CONFIG, registry, overrides=["run.max_time_s=5"])
    execute_run(config, registry, tmp_path / "run", load_installed_hooks=False)
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert saved["collision_monitor"]["enabled"] is True
    assert saved["collision_monitor"]["stops"] == 0, saved["collision_monitor"]["log"]
    assert saved["outcome"] == "timeout" and saved["collisions"] == 0, saved["outcome"]
    assert saved["distance_m"] > 1.0, saved["distance_m"]  # the old stops came before 0.9 m
