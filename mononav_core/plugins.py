"""Plugin discovery through entry points.

Groups ``mononav.depth``, ``mononav.maps``, ``mononav.planners``, ``mononav.vehicles`` map a
name to a component class; ``mononav.hooks`` maps a name to a module (or object) of pluggy
hook implementations. Listing reads only package metadata and never imports a plugin module
(so ``mononav plugins`` does not import torch); a component is imported when a config selects it.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Optional

from .errors import PluginError
from .suggest import did_you_mean
from .interfaces import Component, DepthEstimator, MapBackend, Planner, Recovery, Vehicle, Viewer

__all__ = ["KINDS", "SECTION_KIND", "HOOK_GROUP", "group_of", "PluginInfo", "DISABLE_ENV", "parse_disabled",
           "PluginRegistry", "unknown_name_message"]

KINDS: dict[str, type[Component[Any]]] = {
    "depth": DepthEstimator,
    "maps": MapBackend,
    "planners": Planner,
    "vehicles": Vehicle,
    "recoveries": Recovery,
    "viewers": Viewer,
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
        return self._locate()[0]

    def module_file(self) -> Optional[Path]:
        """The source file of the entry point's module, found without executing it (None when
        it cannot be found or is not a plain .py file)."""
        return self._locate()[1]

    def _locate(self) -> tuple[Optional[str], Optional[Path]]:
        # Top level through every finder (editable installs add their own), then the files of
        # each submodule on disk: nothing is executed.
        parts = self.module.split(".")
        try:
            spec = sys.modules[parts[0]].__spec__ if parts[0] in sys.modules else importlib.util.find_spec(parts[0])
        except (ImportError, ValueError) as exc:
            return f"{type(exc).__name__}: {exc}", None
        if spec is None:
            return f"module {parts[0]!r} not found", None
        search = list(spec.submodule_search_locations or [])
        found_file: Optional[Path] = None
        if spec.origin and spec.origin.endswith(".py"):
            found_file = Path(spec.origin)
        for depth, part in enumerate(parts[1:], start=1):
            name = ".".join(parts[: depth + 1])
            if not search:
                return f"module {'.'.join(parts[:depth])!r} is not a package", None
            found, next_search = False, []
            for loc in search:
                base = Path(loc) / part
                if base.is_dir():
                    found, next_search = True, [str(base)]
                    found_file = base / "__init__.py" if (base / "__init__.py").exists() else None
                    break
                hits = [Path(str(base) + suffix) for suffix in importlib.machinery.all_suffixes()]
                hits = [h for h in hits if h.exists()]
                if hits:
                    found, next_search = True, []
                    found_file = hits[0] if hits[0].suffix == ".py" else None
                    break
            if not found:
                return f"module {name!r} not found", None
            search = next_search
        return None, found_file

    def describe(self) -> str:
        return f"entry point {self.name!r} = {self.value!r} of distribution {self.distribution} {self.version}"

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "value": self.value,
            "distribution": self.distribution,
            "version": self.version,
        }


DISABLE_ENV = "MONONAV_DISABLE_PLUGINS"


def parse_disabled(*values: Optional[str]) -> frozenset[str]:
    """Plugin names from comma-separated strings (the environment variable, repeated flags)."""
    return frozenset(n.strip() for v in values if v for n in str(v).split(",") if n.strip())


class PluginRegistry:
    """Found plugins of every kind. Create one per process or per test; there is no global one.

    ``extra`` registers classes directly (tests, notebooks) as if they were entry points.
    ``disabled``: names of plugins switched off (as pytest's ``-p no:NAME``): an entry-point
    name (every kind with that name) or a distribution name (all its plugins). A disabled
    component cannot be selected and a disabled hook plugin is not loaded. When the registry
    discovers the installed entry points itself and ``disabled`` is None, it reads
    ``MONONAV_DISABLE_PLUGINS`` (comma-separated) from ``environ`` (default ``os.environ``).
    """

    def __init__(self, entry_points: Optional[Iterable[md.EntryPoint]] = None,
                 disabled: Optional[Iterable[str]] = None, environ: Optional[Mapping[str, str]] = None) -> None:
        self._infos: dict[tuple[str, str], PluginInfo] = {}
        self._classes: dict[tuple[str, str], object] = {}
        # Names claimed by two or more enabled distributions (issue 24 N15): refused on use.
        self._conflicts: dict[tuple[str, str], list[PluginInfo]] = {}
        groups = {group_of(k): k for k in KINDS} | {HOOK_GROUP: "hooks"}
        if disabled is None:
            env = os.environ if environ is None else environ
            disabled = parse_disabled(env.get(DISABLE_ENV)) if entry_points is None else ()
        self.disabled: frozenset[str] = frozenset(disabled)
        if entry_points is None:
            entry_points = [ep for group in groups for ep in md.entry_points(group=group)]
        eps = entry_points
        claims: dict[tuple[str, str], list[PluginInfo]] = {}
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
            found = claims.setdefault((kind, ep.name), [])
            if all(i.distribution != info.distribution for i in found):  # one distribution seen twice is one claim
                found.append(info)
        for key, found in claims.items():
            live = [i for i in found if not self.is_disabled(i)]
            self._infos[key] = (live or found)[0]
            if len(live) > 1:
                self._conflicts[key] = live

    def is_disabled(self, info: PluginInfo) -> bool:
        return info.name in self.disabled or info.distribution in self.disabled

    def conflict(self, kind: str, name: str) -> Optional[str]:
        """Why ``name`` cannot be used when two enabled distributions claim it (else None): one
        line naming both and how to choose (disable one with ``--disable-plugin``)."""
        claimants = self._conflicts.get((kind, name))
        if not claimants:
            return None
        who = " and ".join(f"{i.distribution} {i.version} ({i.value})" for i in claimants)
        dists = ", ".join(i.distribution for i in claimants)
        return (f"{kind} plugin {name!r} is claimed by two distributions: {who}; disable one with "
                f"--disable-plugin DISTRIBUTION (one of {dists}) or {DISABLE_ENV}")

    # -- registration for tests and embedding ------------------------------------------------
    def register(self, kind: str, name: str, obj: Any, distribution: str = "(registered in process)") -> None:
        if kind not in KINDS and kind != "hooks":
            raise ValueError(f"unknown plugin kind {kind!r}")
        value = f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', getattr(obj, '__name__', '?'))}"
        info = PluginInfo(kind, name, value, distribution, "-")
        _check_kind(kind, obj, info)  # the same contract as an entry point's
        self._infos[(kind, name)] = info
        self._classes[(kind, name)] = obj
        self._conflicts.pop((kind, name), None)  # an explicit in-process registration decides

    # -- queries ---------------------------------------------------------------------------------
    def infos(self, kind: Optional[str] = None, include_disabled: bool = False) -> list[PluginInfo]:
        """Plugins of ``kind`` (all kinds when None), sorted; disabled ones only on request."""
        return sorted((i for i in self._infos.values() if (kind is None or i.kind == kind)
                       and (include_disabled or not self.is_disabled(i))), key=lambda i: (i.kind, i.name))

    def names(self, kind: str, include_disabled: bool = False) -> list[str]:
        return [i.name for i in self.infos(kind, include_disabled=include_disabled)]

    def info(self, kind: str, name: str) -> PluginInfo:
        found = self._infos.get((kind, name))
        if found is None:
            raise PluginError(unknown_name_message(kind, name, self.names(kind)))
        if self.is_disabled(found):
            raise PluginError(f"{kind} plugin {name!r} ({found.distribution}) is disabled "
                              f"(--disable-plugin / {DISABLE_ENV}: {', '.join(sorted(self.disabled))})")
        clash = self.conflict(kind, name)
        if clash is not None:
            raise PluginError(clash)
        return found

    def load(self, kind: str, name: str) -> Any:
        """Import and return the component class (or hook object) named ``name``.

        Raises PluginError naming the distribution and entry point when it fails to import
        or is not a subclass of the kind's interface.
        """
        key = (kind, name)
        info = self.info(kind, name)  # unknown or disabled: one line
        if key in self._classes:
            return self._classes[key]
        assert info.entry_point is not None  # registered in process: returned from _classes above
        try:
            obj = info.entry_point.load()
        except Exception as exc:  # any import-time failure of a third-party module
            raise PluginError(f"plugin {info.describe()} failed to import: {type(exc).__name__}: {exc}") from exc
        _check_kind(kind, obj, info)
        self._classes[key] = obj
        return obj


def _check_kind(kind: str, obj: Any, info: PluginInfo) -> None:
    """A component must subclass its kind's interface (hook plugins are checked by pluggy)."""
    base = KINDS.get(kind)
    if base is not None and not (isinstance(obj, type) and issubclass(obj, base)):
        raise PluginError(f"plugin {info.describe()} is not a subclass of mononav_core.interfaces.{base.__name__}")


def unknown_name_message(kind: str, name: str, installed: list[str]) -> str:
    hint = did_you_mean(name, installed)
    return f"unknown {kind} plugin {name!r} (installed: {', '.join(installed) or 'none'}){hint}"
