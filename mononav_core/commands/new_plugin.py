"""``mononav new-plugin KIND NAME``: write a working plugin distribution with its contract tests.

The distribution (``mononav-NAME``, package ``mononav_NAME``) registers the component through
its entry point exactly as the first-party plugins do; every component kind has a template (see
:mod:`mononav_core.plugin_templates` for what each one does). Install it with ``pip install -e mononav-NAME`` and run
``python -m pytest mononav-NAME/tests``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import TYPE_CHECKING, Optional
from string import Template

from .. import __version__
from ..errors import InputError
from ..plugins import group_of, HOOK_GROUP

if TYPE_CHECKING:
    from ..cli import CommandSet
    from ..plugins import PluginRegistry

__all__ = ["write_plugin", "add_command"]

_NAME = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")
NAME_MAX = 40  # the package, the distribution and the entry point all carry the name
RESERVED = frozenset({"core", "testing", "plugin", "plugins"})  # mononav_core and friends, whether installed or not


def check_name(kind: str, name: str, registry: Optional[PluginRegistry] = None) -> None:
    """One line when ``name`` cannot be a plugin's name: not lowercase words joined by '-',
    too long, or its package ``mononav_NAME`` / distribution ``mononav-NAME`` / entry point
    would shadow what is installed (``core``, ``depth``, ``maps``...: a package of that name
    on the path breaks ``mononav`` itself), issue 24 N30."""
    import importlib.metadata as md
    import importlib.util

    shown = name if len(name) <= 60 else name[:57] + "..."
    if not _NAME.match(name):
        raise InputError(f"NAME {shown!r}: expected lowercase letters and digits, words joined by '-', "
                         "e.g. 'creep' or 'wide-fan' (it becomes the Python package mononav_NAME)")
    if len(name) > NAME_MAX:
        raise InputError(f"NAME {shown!r}: {len(name)} characters, at most {NAME_MAX}")
    package = "mononav_" + name.replace("-", "_")
    if name in RESERVED:
        raise InputError(f"NAME {name!r}: reserved (package {package} is MonoNav's own); choose another name")
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None:
        where = spec.origin or ", ".join(spec.submodule_search_locations or []) or "?"
        raise InputError(f"NAME {name!r}: a package {package} is already installed ({where}); a plugin of that "
                         "name would shadow it: choose another name")
    try:
        dist = md.distribution(f"mononav-{name}")
    except md.PackageNotFoundError:
        dist = None
    if dist is not None:
        raise InputError(f"NAME {name!r}: the distribution mononav-{name} {dist.version} is already installed; "
                         "choose another name")
    if registry is not None:
        info = next((i for i in registry.infos(kind, include_disabled=True) if i.name == name), None)
        if info is not None:
            raise InputError(f"NAME {name!r}: a {kind} plugin of that name is already installed "
                             f"(distribution {info.distribution}); choose another name")


def write_plugin(kind: str, name: str, folder: Path, registry: Optional[PluginRegistry] = None) -> Path:
    """Write the distribution into ``folder`` (which must not exist yet); returns it.
    ``registry``: installed plugins, whose names are refused (:func:`check_name`)."""
    from ..plugin_templates import COMMON, TEMPLATES

    if kind not in TEMPLATES:
        raise InputError(f"KIND {kind!r}: expected one of {', '.join(sorted(TEMPLATES))}")
    check_name(kind, name, registry)
    folder = Path(folder)
    if folder.exists():
        raise InputError(f"{folder}: already exists; choose another --output or remove it")
    files, entry_value, kind_word, usage = TEMPLATES[kind]
    package = "mononav_" + name.replace("-", "_")
    values = {
        "name": name, "dist": f"mononav-{name}", "package": package, "kind": kind, "kind_word": kind_word,
        "cls": "".join(part.capitalize() for part in name.split("-")),
        "group": HOOK_GROUP if kind == "hooks" else group_of(kind),
        "core_version": __version__,
    }
    values["entry_value"] = Template(entry_value).substitute(values)
    values["usage"] = Template(usage).substitute(values)
    try:
        for rel, text in {**COMMON, **files}.items():
            path = folder / Template(rel).substitute(values)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(Template(text).substitute(values))
    except OSError as exc:
        raise InputError(f"{folder}: cannot write the plugin ({exc.strerror or exc})") from None
    return folder


def _run(args: argparse.Namespace) -> int:
    folder = Path(args.output) if args.output else Path(f"mononav-{args.name}")
    from ..cli import plugin_registry

    write_plugin(args.kind, args.name, folder, plugin_registry(args))
    print(f"wrote {folder}: pip install -e {folder} && python -m pytest {folder / 'tests'}")
    return 0


def add_command(subparsers: CommandSet) -> None:
    from ..plugin_templates import TEMPLATES

    kinds = ", ".join(sorted(TEMPLATES))
    p = subparsers.add_parser("new-plugin", help=f"write a working plugin distribution ({kinds}) with its tests",
                              description="Write mononav-NAME/: pyproject.toml with the entry point, the package, and tests "
                                          "that run the core's contract suite for the kind.")
    p.add_argument("kind", metavar="KIND", help=kinds)
    p.add_argument("name", metavar="NAME", help="plugin name (the entry-point name and the config's type)")
    p.add_argument("--output", type=Path, help="folder to create (default: ./mononav-NAME)")
    p.set_defaults(func=_run)
