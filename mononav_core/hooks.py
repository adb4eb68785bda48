"""Lifecycle hooks (pluggy, project name "mononav").

Recorders, visualisers and metric collectors implement these and are loaded from the entry
point group ``mononav.hooks`` (every installed, not disabled hook plugin is loaded, as pytest
does; keep their modules light to import). The run recorder of the core is itself one of them.

The specs are a checked contract: an implementation whose name is not a spec (a misspelt
``mononav_frame_procesed``) or whose arguments are not the spec's is a one-line
:class:`~mononav_core.errors.PluginError` naming the plugin, raised before anything flies.
None of the hooks returns a value the core uses, so none is ``firstresult``; none is
``historic`` either (every hook plugin is registered before the first call, and callers call
``mononav_add_commands`` directly).
"""

from __future__ import annotations

import argparse
import os
from typing import Any, Iterable, Optional, TYPE_CHECKING, Union

import pluggy

from .errors import PluginError
from .suggest import did_you_mean

if TYPE_CHECKING:  # annotations only: the loop imports this module
    import ast

    from .cli import CommandSet
    from .loop import Run, StepRecord
    from .pipeline import FrameRecord
    from .plugins import PluginRegistry
    from .types import Plan, Stop, VehicleState

__all__ = ["PROJECT", "hookspec", "hookimpl", "MonoNavHookSpec", "HOOK_NAMES", "make_plugin_manager",
           "register_checked", "refuse_unknown_hooks", "check_hooks", "implemented_hooks", "declared_hooks"]

PROJECT = "mononav"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class MonoNavHookSpec:
    @hookspec
    def mononav_run_start(self, run: "Run") -> None:
        """A run begins. ``run``: the :class:`mononav_core.loop.Run` (config, components, folder)."""

    @hookspec
    def mononav_frame_processed(self, run: "Run", record: "FrameRecord") -> None:
        """A frame was retargeted, estimated and fused. ``record``: :class:`mononav_core.pipeline.FrameRecord`."""

    @hookspec
    def mononav_plan_computed(self, run: "Run", state: "VehicleState", result: "Union[Plan, Stop]") -> None:
        """The planner answered. ``state``: VehicleState; ``result``: Plan or Stop."""

    @hookspec
    def mononav_step(self, run: "Run", record: "StepRecord") -> None:
        """One setpoint was flown. ``record``: :class:`mononav_core.loop.StepRecord`."""

    @hookspec
    def mononav_run_end(self, run: "Run", summary: dict[str, Any]) -> None:
        """The run ended; ``summary``: the summary so far (:class:`mononav_core.summary.RunSummary` as a
        dict). Keys a hook adds are kept under ``extras[<its plugin name>]``; the recorder writes it last."""

    @hookspec
    def mononav_add_commands(self, subparsers: "CommandSet", registry: "PluginRegistry") -> None:
        """Add CLI subcommands through ``subparsers``, a :class:`mononav_core.cli.CommandSet`:
        ``subparsers.add(NAME, help=..., run=FUNCTION)`` returns the command's
        ``argparse.ArgumentParser`` for its arguments (``add_parser`` + ``set_defaults(func=...)``
        still work). ``FUNCTION(args)`` returns the exit status; ``args.registry`` is the plugin
        registry with ``--disable-plugin`` applied. See docs/plugins.md, "Commands".
        """


HOOK_NAMES: tuple[str, ...] = tuple(sorted(n for n in vars(MonoNavHookSpec) if n.startswith("mononav_")))


def implemented_hooks(plugin: object) -> list[str]:
    """Names of the attributes of ``plugin`` marked as mononav hook implementations."""
    names = []
    for attr in dir(plugin):
        try:
            value = getattr(plugin, attr)
        except Exception:  # a property of a third-party object may raise; it is not a hook then
            continue
        if getattr(value, PROJECT + "_impl", None) is not None:
            names.append(attr)
    return sorted(names)


def check_hooks(pm: pluggy.PluginManager, plugin: object, name: str, describe: str = "") -> None:
    """Refuse a registered plugin whose hook implementations match no spec (misspelt names):
    one line naming the plugin, the hook and the closest spec."""
    who = describe or f"hook plugin {name!r}"
    for hook_name in implemented_hooks(plugin):
        if hook_name not in HOOK_NAMES:
            pm.unregister(plugin)
            raise PluginError(f"{who} implements {hook_name!r}, which is not a mononav hook"
                              f"{did_you_mean(hook_name, HOOK_NAMES)} (hooks: {', '.join(HOOK_NAMES)})")


def refuse_unknown_hooks(plugin: object, name: str, describe: str = "") -> None:
    """:func:`check_hooks` before registering: one line for a hook name that is no mononav hook."""
    who = describe or f"hook plugin {name!r}"
    for hook_name in implemented_hooks(plugin):
        if hook_name not in HOOK_NAMES:
            raise PluginError(f"{who} implements {hook_name!r}, which is not a mononav hook"
                              f"{did_you_mean(hook_name, HOOK_NAMES)} (hooks: {', '.join(HOOK_NAMES)})")


def register_checked(pm: pluggy.PluginManager, plugin: object, name: str, describe: str = "") -> None:
    """``pm.register`` with pluggy's validation turned into one line naming the plugin."""
    who = describe or f"hook plugin {name!r}"
    try:
        pm.register(plugin, name=name)
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"{who} does not match the mononav hook specs: {exc}") from None
    check_hooks(pm, plugin, name, describe)


def make_plugin_manager(registry: "Optional[PluginRegistry]" = None, load_installed: bool = True,
                        extra: Iterable[tuple[str, object]] = ()) -> pluggy.PluginManager:
    """A new manager with the specs; with ``load_installed`` every enabled ``mononav.hooks``
    plugin of ``registry`` (disabled ones are skipped, see PluginRegistry). Each plugin is
    checked against the specs (pluggy's ``check_pending``), so a misspelt hook is an error
    here, never a silently uncalled function."""
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MonoNavHookSpec)
    if load_installed and registry is not None:
        for info in registry.infos("hooks"):
            register_checked(pm, registry.load("hooks", info.name), info.name, f"hook plugin {info.describe()}")
    for name, plugin in extra:
        register_checked(pm, plugin, name)
    try:
        pm.check_pending()  # belt and braces: anything pluggy itself finds unmatched
    except pluggy.PluginValidationError as exc:
        raise PluginError(str(exc).splitlines()[0]) from None
    return pm


def declared_hooks(source_file: str | os.PathLike[str], attr: Optional[str] = None) -> Optional[list[str]]:
    """Hook names a plugin module declares, read from its source without importing it (so
    ``mononav plugins`` stays import-free): functions named ``mononav_*`` carrying a
    ``hookimpl`` decorator, inside class ``attr`` when the entry point names a class of that
    file, else anywhere in the file. None when the file cannot be read or parsed."""
    import ast
    from pathlib import Path

    try:
        tree = ast.parse(Path(source_file).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return None
    scope: ast.AST = tree
    if attr:
        top = attr.split(".")[0]
        scope = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == top), tree)

    def marked(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
        return any("hookimpl" in ast.unparse(d) for d in fn.decorator_list)

    return sorted({n.name for n in ast.walk(scope) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                   and n.name.startswith("mononav_") and marked(n)})
