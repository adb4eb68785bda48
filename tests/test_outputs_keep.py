"""What a run folder keeps (``output.keep``) and where a run came from (``summary.provenance``): issue 26 item 9."""

from __future__ import annotations

import hashlib
import json

import pytest

from core_helpers import write_toy_config
from mononav_core.config import load_config
from mononav_core.runner import execute_run

ALWAYS = {"summary.json", "config.yaml"}


def fly(tmp_path, registry, keep):
    config = load_config(write_toy_config(tmp_path, output={"keep": keep, "progress": "off"}), registry)
    out = tmp_path / f"run-{keep}"
    summary, _ = execute_run(config, registry, out, load_installed_hooks=False)
    return summary, out


@pytest.mark.parametrize("keep", ["summary", "summary+map"])
def test_keep_leaves_only_what_it_names(tmp_path, registry, keep):
    summary, out = fly(tmp_path, registry, keep)
    names = {p.name for p in out.iterdir()}
    maps = {n for n in names if n.startswith("map")}
    assert names - maps == ALWAYS
    assert bool(maps) == (keep == "summary+map")
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["outcome"] == summary["outcome"] == "goal_reached"
    assert {"steps.csv", "frames.csv"} <= set(on_disk["artifacts"]["removed_by_keep"])
    assert ("map" in on_disk["artifacts"]) == (keep == "summary+map")


def test_everything_is_the_default_and_records_provenance(tmp_path, registry):
    summary, out = fly(tmp_path, registry, "everything")
    assert {"steps.csv", "frames.csv", "recording", "top_down.png"} <= {p.name for p in out.iterdir()}
    prov = json.loads((out / "summary.json").read_text())["provenance"]
    from mononav_core import __version__

    assert prov["mononav_version"] == __version__
    assert prov["config_sha256"] == "sha256:" + hashlib.sha256((out / "config.yaml").read_bytes()).hexdigest()
    assert prov["date_utc"].endswith("+00:00") and prov["command_line"]
    assert prov["git_commit"] is None or len(prov["git_commit"].split("+")[0]) == 40


def test_keep_refuses_other_words(tmp_path, registry):
    from mononav_core.errors import ConfigError

    with pytest.raises(ConfigError, match=r"output\.keep"):
        load_config(write_toy_config(tmp_path, output={"keep": "all"}), registry)
