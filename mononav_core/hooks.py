"""Lifecycle hooks (pluggy, project name "mononav").

Recorders, visualisers and metric collectors implement these and are loaded from the entry
point group ``mononav.hooks`` (every installed hook plugin is loaded, as pytest does; keep
their modules light to import). The run recorder of the core is itself one of them.
"""

from __future__ import annotations

import pluggy

PROJECT = "mononav"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class MonoNavHookSpec:
    @hookspec
    def mononav_run_start(self, run):
        """A run begins. ``run``: the :class:`mononav_core.loop.Run` (config, components, folder)."""

    @hookspec
    def mononav_frame_processed(self, run, record):
        """A frame was retargeted, estimated and fused. ``record``: :class:`mononav_core.loop.FrameRecord`."""

    @hookspec
    def mononav_plan_computed(self, run, state, result):
        """The planner answered. ``state``: VehicleState; ``result``: Plan or Stop."""

    @hookspec
    def mononav_step(self, run, record):
        """One setpoint was flown. ``record``: :class:`mononav_core.loop.StepRecord`."""

    @hookspec
    def mononav_run_end(self, run, summary):
        """The run ended; ``summary`` is the dict written to summary.json (hooks may add keys)."""

    @hookspec
    def mononav_add_commands(self, subparsers, registry):
        """Add CLI subcommands: ``subparsers`` is argparse's; set ``func`` via ``set_defaults``.

        The function gets the parsed ``args`` and returns an exit status.
        """


def make_plugin_manager(registry=None, load_installed: bool = True) -> pluggy.PluginManager:
    """A new manager with the specs; with ``load_installed`` all ``mononav.hooks`` plugins."""
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MonoNavHookSpec)
    if load_installed and registry is not None:
        for info in registry.infos("hooks"):
            pm.register(registry.load("hooks", info.name), name=info.name)
    return pm
