"""The ``viewer`` section: a hook plugin with params, built per run, fed the lifecycle hooks."""

from __future__ import annotations

import pytest
from pydantic import Field

from core_helpers import write_toy_config
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.hooks import hookimpl
from mononav_core.interfaces import Params, Viewer
from mononav_core.runner import execute_run

SEEN: dict = {}


class CountingParams(Params):
    mode: str = Field("save", pattern="^(save|spawn)$")


class CountingViewer(Viewer):
    Params = CountingParams

    def __init__(self, params=None, context=None):
        super().__init__(params, context)
        SEEN.clear()
        SEEN.update(frames=0, plans=0, mode=self.params.mode, folder=self.context.output_dir, closed=False)

    @hookimpl
    def mononav_frame_processed(self, run, record):
        SEEN["frames"] += 1

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        SEEN["plans"] += 1

    def close(self):
        SEEN["closed"] = True


@pytest.fixture
def viewer_registry(registry):
    registry.register("viewers", "counting", CountingViewer)
    return registry


def test_a_configured_viewer_sees_every_frame_and_plan_and_is_closed(tmp_path, viewer_registry):
    config = load_config(write_toy_config(tmp_path, viewer={"type": "counting", "mode": "spawn"}), viewer_registry)
    summary, _ = execute_run(config, viewer_registry, tmp_path / "run")
    assert SEEN == {"frames": summary["frames"], "plans": summary["replans"], "mode": "spawn",
                    "folder": tmp_path / "run", "closed": True}
    assert config.dump()["viewer"] == {"type": "counting", "mode": "spawn"}


def test_no_viewer_section_builds_no_viewer(tmp_path, viewer_registry):
    SEEN.clear()
    config = load_config(write_toy_config(tmp_path), viewer_registry)
    execute_run(config, viewer_registry, None)
    assert SEEN == {} and config.viewer is None


def test_viewer_mistakes_are_one_line(tmp_path, viewer_registry):
    with pytest.raises(ConfigError, match=r"viewer.type: unknown viewers plugin 'countin'.*did you mean 'counting'"):
        load_config(write_toy_config(tmp_path, viewer={"type": "countin"}), viewer_registry)
    with pytest.raises(ConfigError, match=r"viewer.mode"):
        load_config(write_toy_config(tmp_path, viewer={"type": "counting", "mode": "loud"}), viewer_registry)


class MisspeltViewer(CountingViewer):
    """A third-party viewer whose hook name has a typo: pluggy alone would register it and never call it."""

    @hookimpl
    def mononav_frame_procesed(self, run, record):
        SEEN["frames"] += 1


def test_a_viewer_with_a_misspelt_hook_is_refused_like_every_hook_plugin(tmp_path, viewer_registry):
    from mononav_core.errors import PluginError

    viewer_registry.register("viewers", "typo", MisspeltViewer)
    config = load_config(write_toy_config(tmp_path, viewer={"type": "typo"}), viewer_registry)
    with pytest.raises(PluginError) as exc:
        execute_run(config, viewer_registry, tmp_path / "run")
    message = str(exc.value)
    assert "viewer plugin 'typo'" in message and "'mononav_frame_procesed'" in message
    assert "did you mean 'mononav_frame_processed'" in message and "\n" not in message
    assert SEEN["closed"] and SEEN["frames"] == 0  # built, closed again, nothing flown
    assert not (tmp_path / "run").exists()  # refused before the run folder is kept
