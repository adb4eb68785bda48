"""Plugin discovery through entry points.

Groups ``mononav.depth``, ``mononav.maps``, ``mononav.planners``, ``mononav.vehicles`` map a
name to a component class; ``mononav.hooks`` maps a name to a module (or object) of pluggy
hook implementations. Listing reads only package metadata and never imports a plugin module
(so ``mononav plugins`` does not import torch); a component is imported when a config selects it.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata as md
import importlib.machinery
import importlib.util
import sys
from pathlib import Path
from dataclasses import dataclass
from typing import Iterable, Optional

from .errors import PluginError
from .interfaces import Component, DepthEstimator, MapBackend, Planner, Recovery, Vehicle

KINDS: dict[str, type[Component]] = {
    "depth": DepthEstimator,
    "maps": MapBackend,
    "planners": Planner,
    "vehicles": Vehicle,
    "recoveries": Recovery,
}
# Config section name -> kind.
SECTION_KIND = {"depth": "depth", "map": "maps", "planner": "planners", "vehicle": "vehicles"}
HOOK_GROUP = "mononav.hooks"


def group_of(kind: str) -> str:
    return f"mononav.{kind}"


@dataclass(frozen=True)
class PluginInfo:
    """One entry point, described from metadata only."""

    kind: str  # depth | maps | planners | vehicles | hooks
    name: str
    value: str  # "module:attr"
    distribution: str
    version: str
    entry_point: Optional[md.EntryPoint] = None

    @property
    def module(self) -> str:
        return self.value.split(":")[0]

    def locate_problem(self) -> Optional[str]:
        """Why the module cannot be found, without executing it (None when it can be)."""
        # Top level through every finder (editable installs add their own), then the files of
        # each submodule on disk: nothing is executed.
        parts = self.module.split(".")
        try:
            spec = sys.modules[parts[0]].__spec__ if parts[0] in sys.modules else importlib.util.find_spec(parts[0])
        except (ImportError, ValueError) as exc:
            return f"{type(exc).__name__}: {exc}"
        if spec is None:
            return f"module {parts[0]!r} not found"
        search = list(spec.submodule_search_locations or [])
        for depth, part in enumerate(parts[1:], start=1):
            name = ".".join(parts[: depth + 1])
            if not search:
                return f"module {'.'.join(parts[:depth])!r} is not a package"
            found, next_search = False, []
            for loc in search:
                base = Path(loc) / part
                if base.is_dir():
                    found, next_search = True, [str(base)]
                    break
                if any(Path(str(base) + suffix).exists() for suffix in importlib.machinery.all_suffixes()):
                    found, next_search = True, []
                    break
            if not found:
                return f"module {name!r} not found"
            search = next_search
        return None

    def describe(self) -> str:
        return f"entry point {self.name!r} = {self.value!r} of distribution {self.distribution} {self.version}"

    def as_dict(self) -> dict:
        return {
            "kind": self.kind,
            "name": self.name,
            "value": self.value,
            "distribution": self.distribution,
            "version": self.version,
        }


class PluginRegistry:
    """Found plugins of every kind. Create one per process or per test; there is no global one.

    ``extra`` registers classes directly (tests, notebooks) as if they were entry points.
    """

    def __init__(self, entry_points: Optional[Iterable[md.EntryPoint]] = None):
        self._infos: dict[tuple[str, str], PluginInfo] = {}
        self._classes: dict[tuple[str, str], object] = {}
        groups = {group_of(k): k for k in KINDS} | {HOOK_GROUP: "hooks"}
        if entry_points is None:
            entry_points = [ep for group in groups for ep in md.entry_points(group=group)]
        eps = entry_points
        for ep in eps:
            kind = groups.get(ep.group)
            if kind is None:
                continue
            dist = getattr(ep, "dist", None)
            info = PluginInfo(
                kind=kind,
                name=ep.name,
                value=ep.value,
                distribution=dist.metadata["Name"] if dist is not None else "?",
                version=dist.version if dist is not None else "?",
                entry_point=ep,
            )
            self._infos.setdefault((kind, ep.name), info)

    # -- registration for tests and embedding ------------------------------------------------
    def register(self, kind: str, name: str, obj, distribution: str = "(registered in process)") -> None:
        if kind not in KINDS and kind != "hooks":
            raise ValueError(f"unknown plugin kind {kind!r}")
        value = f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', getattr(obj, '__name__', '?'))}"
        self._infos[(kind, name)] = PluginInfo(kind, name, value, distribution, "-")
        self._classes[(kind, name)] = obj

    # -- queries ---------------------------------------------------------------------------------
    def infos(self, kind: Optional[str] = None) -> list[PluginInfo]:
        return sorted((i for i in self._infos.values() if kind is None or i.kind == kind), key=lambda i: (i.kind, i.name))

    def names(self, kind: str) -> list[str]:
        return [i.name for i in self.infos(kind)]

    def info(self, kind: str, name: str) -> PluginInfo:
        try:
            return self._infos[(kind, name)]
        except KeyError:
            raise PluginError(unknown_name_message(kind, name, self.names(kind))) from None

    def load(self, kind: str, name: str):
        """Import and return the component class (or hook object) named ``name``.

        Raises PluginError naming the distribution and entry point when it fails to import
        or is not a subclass of the kind's interface.
        """
        key = (kind, name)
        if key in self._classes:
            return self._classes[key]
        info = self.info(kind, name)
        try:
            obj = info.entry_point.load()
        except Exception as exc:  # any import-time failure of a third-party module
            raise PluginError(f"plugin {info.describe()} failed to import: {type(exc).__name__}: {exc}") from exc
        if kind in KINDS:
            base = KINDS[kind]
            if not (isinstance(obj, type) and issubclass(obj, base)):
                raise PluginError(
                    f"plugin {info.describe()} is not a subclass of mononav_core.interfaces.{base.__name__}"
                )
        self._classes[key] = obj
        return obj


def unknown_name_message(kind: str, name: str, installed: list[str]) -> str:
    close = difflib.get_close_matches(str(name), installed, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown {kind} plugin {name!r} (installed: {', '.join(installed) or 'none'}){hint}"
