"""``mononav new-plugin KIND NAME``: write a working plugin distribution with its contract tests.

The distribution (``mononav-NAME``, package ``mononav_NAME``) registers the component through
its entry point exactly as the first-party plugins do; see :mod:`mononav_core.plugin_templates`
for what each kind's template does. Install it with ``pip install -e mononav-NAME`` and run
``python -m pytest mononav-NAME/tests``.
"""

from __future__ import annotations

import re
from pathlib import Path
from string import Template

from .. import __version__
from ..errors import InputError
from ..plugins import group_of, HOOK_GROUP

__all__ = ["write_plugin", "add_command"]

_NAME = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")


def write_plugin(kind: str, name: str, folder: Path) -> Path:
    """Write the distribution into ``folder`` (which must not exist yet); returns it."""
    from ..plugin_templates import COMMON, TEMPLATES

    if kind not in TEMPLATES:
        raise InputError(f"KIND {kind!r}: templates exist for {', '.join(sorted(TEMPLATES))} "
                         "(maps, vehicles, recoveries: subclass the interface and its contract suite, see docs/plugins.md)")
    if not _NAME.match(name):
        raise InputError(f"NAME {name!r}: expected lowercase letters and digits, words joined by '-', e.g. 'creep' or 'wide-fan'")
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


def _run(args) -> int:
    folder = Path(args.output) if args.output else Path(f"mononav-{args.name}")
    write_plugin(args.kind, args.name, folder)
    print(f"wrote {folder}: pip install -e {folder} && python -m pytest {folder / 'tests'}")
    return 0


def add_command(subparsers) -> None:
    p = subparsers.add_parser("new-plugin", help="write a working plugin distribution (planners, depth, hooks) with its tests",
                              description="Write mononav-NAME/: pyproject.toml with the entry point, the package, and tests "
                                          "that run the core's contract suite for the kind.")
    p.add_argument("kind", metavar="KIND", help="planners, depth or hooks")
    p.add_argument("name", metavar="NAME", help="plugin name (the entry-point name and the config's type)")
    p.add_argument("--output", type=Path, help="folder to create (default: ./mononav-NAME)")
    p.set_defaults(func=_run)
