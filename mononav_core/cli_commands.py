"""How commands join the ``mononav`` parser: the :class:`CommandSet` that built-in commands and
hook plugins add to (the stable, documented plugin-command API), the plugins' commands themselves
(:func:`add_plugin_commands`) and the CONFIG / ``--set`` arguments a command may share with
``mononav run``. ``mononav_core.cli`` re-exports every public name here."""

from __future__ import annotations

import argparse
import copy
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional

from .errors import MonoNavError, PluginError

if TYPE_CHECKING:
    from .plugins import PluginRegistry

__all__ = ["CommandSet", "add_plugin_commands", "add_config_arguments"]

log = logging.getLogger(__name__)


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """The CONFIG positional and repeatable ``--set KEY=VALUE`` overrides (for commands that take a config)."""
    parser.add_argument("config", type=Path, help="YAML config file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. planner.min_clearance_m=0.3 (repeatable)")


class CommandSet:
    """Where commands are added: what ``mononav_add_commands(subparsers, registry)`` receives as
    ``subparsers``. It owns the command slot of the ``mononav`` parser, so argparse's own
    sub-parser object is never handed out.

    ``add(NAME, help=..., run=FUNCTION)`` adds the command ``mononav NAME`` and returns its
    ``argparse.ArgumentParser`` for the command's own arguments; ``FUNCTION(args)`` gets the
    parsed arguments (``args.registry``: the installed plugins with ``--disable-plugin``
    applied) and returns the exit status. ``config_arguments=True`` adds the CONFIG positional
    and ``--set`` as for ``mononav run``. ``add_parser(NAME, **kwargs)`` (then
    ``set_defaults(func=...)``) is kept for plugins written before ``add``. A name that is
    already a command is refused with one line naming both owners."""

    def __init__(self, parser: argparse.ArgumentParser, owner: str = "mononav") -> None:
        """Gives ``parser`` its COMMAND slot (``args.command`` names the command chosen)."""
        self._sub = parser.add_subparsers(dest="command", metavar="COMMAND")
        self.owner = owner
        self._owners: dict[str, str] = {}  # command word -> who added it; shared by for_owner's views

    def names(self) -> list[str]:
        """Every command added so far (built-in and from plugins)."""
        return sorted(self._owners)

    def owner_of(self, name: str) -> Optional[str]:
        return self._owners.get(name)

    def for_owner(self, owner: str) -> CommandSet:
        """The same set, adding on behalf of ``owner`` (named when a command clashes)."""
        view = copy.copy(self)  # shallow: the same parser slot and the same owners table
        view.owner = owner
        return view

    def _claim(self, name: str, aliases: tuple[str, ...] | list[str] = ()) -> None:
        for word in (name, *aliases):
            if not isinstance(word, str) or not word or word.startswith("-") or any(c.isspace() for c in word):
                raise PluginError(f"{self.owner}: command name {word!r}: expected one word")
            if word in self._owners:
                raise PluginError(f"{self.owner}: command {word!r} already belongs to {self._owners[word]}")

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        self._claim(name, kwargs.get("aliases", ()))
        parser: argparse.ArgumentParser = self._sub.add_parser(name, **kwargs)
        for word in (name, *kwargs.get("aliases", ())):
            self._owners[word] = self.owner
        return parser

    def add(self, name: str, *, help: str, run: Callable[[argparse.Namespace], int], description: Optional[str] = None,
            config_arguments: bool = False) -> argparse.ArgumentParser:
        if not callable(run):
            raise PluginError(f"{self.owner}: command {name!r}: run must be a function of the parsed arguments")
        parser = self.add_parser(name, help=help, description=description or help)
        if config_arguments:
            add_config_arguments(parser)
        parser.set_defaults(func=run)
        return parser


def add_plugin_commands(commands: CommandSet, registry: PluginRegistry) -> None:
    """Commands from the enabled hook plugins of ``registry``, each plugin on its own (so a clash
    or a failure names that plugin); a broken hook plugin is reported (one line) and skipped so
    that the other commands stay usable (``mononav run`` still refuses to run with it). Every
    hook plugin passes the same hook-name check as in a run; disabled ones are not loaded."""
    import pluggy

    from .hooks import PROJECT, MonoNavHookSpec, register_checked

    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MonoNavHookSpec)
    loaded = []
    for info in registry.infos("hooks"):
        try:
            plugin = registry.load("hooks", info.name)
            register_checked(pm, plugin, info.name, f"hook plugin {info.describe()}")
        except MonoNavError as exc:
            log.warning("%s; its commands are unavailable", exc)
            continue
        loaded.append((info, plugin))
    for info, plugin in loaded:
        others = [p for _, p in loaded if p is not plugin]
        caller = pm.subset_hook_caller("mononav_add_commands", remove_plugins=others)
        try:
            caller(subparsers=commands.for_owner(f"hook plugin {info.name!r} ({info.distribution})"), registry=registry)
        except (MonoNavError, argparse.ArgumentError) as exc:
            log.warning("%s; its other commands are unavailable", exc)
