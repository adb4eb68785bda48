"""The ``hooks`` template of ``mononav new-plugin``: a hook plugin counting a run's events (placeholders: see the package)."""

__all__ = ["HOOKS"]

HOOKS = {
    "$package/__init__.py": '''"""$dist: the ``$name`` hook plugin (counts what a run did into its summary)."""

from __future__ import annotations

from mononav_core.hooks import hookimpl

__all__ = ["${cls}Hooks", "plugin"]


class ${cls}Hooks:
    """Counts frames, plans and steps of each run; ``mononav_run_end`` writes them into the
    summary as ``${package}_counts``. State lives on the instance, reset at each run start."""

    def __init__(self):
        self.counts = {"frames": 0, "plans": 0, "stops": 0, "steps": 0}

    @hookimpl
    def mononav_run_start(self, run):
        self.counts = dict.fromkeys(self.counts, 0)

    @hookimpl
    def mononav_frame_processed(self, run, record):
        self.counts["frames"] += 1

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        self.counts["stops" if type(result).__name__ == "Stop" else "plans"] += 1

    @hookimpl
    def mononav_step(self, run, record):
        self.counts["steps"] += 1

    @hookimpl
    def mononav_run_end(self, run, summary):
        summary["${package}_counts"] = dict(self.counts)


plugin = ${cls}Hooks()  # what the entry point names
''',
    "tests/test_hooks.py": '''"""The hook plugin matches the core's hook specs and counts a run's events."""

from mononav_core.hooks import implemented_hooks, make_plugin_manager
from mononav_core.types import Plan, Stop
from $package import ${cls}Hooks


def test_hooks_match_the_specs_and_count():
    hooks = ${cls}Hooks()
    pm = make_plugin_manager(extra=[("$name", hooks)])  # refuses misspelt hooks or wrong arguments
    assert set(implemented_hooks(hooks)) >= {"mononav_run_start", "mononav_run_end"}
    pm.hook.mononav_run_start(run=None)
    pm.hook.mononav_frame_processed(run=None, record=None)
    pm.hook.mononav_plan_computed(run=None, state=None, result=Stop("blocked"))
    pm.hook.mononav_step(run=None, record=None)
    summary = {}
    pm.hook.mononav_run_end(run=None, summary=summary)
    assert summary["${package}_counts"] == {"frames": 1, "plans": 0, "stops": 1, "steps": 1}
''',
}
