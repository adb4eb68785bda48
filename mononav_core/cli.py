"""The ``mononav`` command line.

User mistakes (bad config, unknown plugin, bad input file) print ONE line and exit 2; a run
that fails mid-flight exits 1 after landing and saving; Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from pathlib import Path

from . import __version__
from .errors import MonoNavError

EXIT_RUN_ERROR = 1
EXIT_INTERRUPTED = 130


def _registry():
    from .plugins import PluginRegistry

    return PluginRegistry()


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """The CONFIG positional and repeatable ``--set KEY=VALUE`` overrides (for commands that take a config)."""
    parser.add_argument("config", type=Path, help="YAML config file")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. planner.min_clearance_m=0.3 (repeatable)")


def _cmd_run(args) -> int:
    from .config import load_config
    from .runner import execute_run, new_run_dir

    registry = _registry()
    config = load_config(args.config, registry, args.overrides)
    out = Path(args.output) if args.output else new_run_dir(config)
    progress = {"on": True, "off": False}.get(config.output.progress, sys.stderr.isatty())
    summary, run = execute_run(config, registry, out, progress=progress)
    keys = ("outcome", "progress_to_goal", "collisions", "min_clearance_m", "distance_m", "frames", "replans", "sim_time_s", "wall_time_s")
    print(" ".join(f"{k}={summary.get(k)}" for k in keys))
    if summary.get("reason"):
        print(f"reason: {summary['reason']}")
    print(f"outputs: {out}")
    if summary["outcome"] == "error":
        print(f"mononav: error: {summary.get('error')}", file=sys.stderr)
        return EXIT_RUN_ERROR
    if summary["outcome"] == "interrupted":
        return EXIT_INTERRUPTED
    return 0


def _cmd_plugins(args) -> int:
    registry = _registry()
    rows = []
    for info in registry.infos():
        row = info.as_dict()
        problem = info.locate_problem()
        if problem is None and args.check:
            try:
                registry.load(info.kind, info.name)
            except MonoNavError as exc:
                problem = str(exc)
        row["status"] = "ok" if problem is None else "broken"
        if problem:
            row["problem"] = problem
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    headers = ["kind", "name", "distribution", "version", "status", "value"]
    widths = {h: max(len(h), *(len(str(r.get(h, ""))) for r in rows)) if rows else len(h) for h in headers}
    print("  ".join(h.upper().ljust(widths[h]) for h in headers))
    for r in rows:
        print("  ".join(str(r.get(h, "")).ljust(widths[h]) for h in headers))
        if r.get("problem"):
            print(f"    ! {r['problem']}")
    return 0


def _cmd_config_check(args) -> int:
    from .config import load_config

    config = load_config(args.config, _registry(), args.overrides)
    print(f"{config.source}: ok")
    return 0


def _cmd_config_show(args) -> int:
    from .config import load_config

    config = load_config(args.config, _registry(), args.overrides)
    sys.stdout.write(config.to_yaml())
    return 0


def build_parser(with_plugin_commands: bool = True, registry=None) -> argparse.ArgumentParser:
    """The parser; ``with_plugin_commands`` imports hook plugins to add their subcommands."""
    parser = argparse.ArgumentParser(prog="mononav", description="MonoNav: monocular navigation for small robots")
    parser.add_argument("--version", action="version", version=f"mononav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="fly a config (simulator or robot) and write a run folder")
    add_config_arguments(p)
    p.add_argument("--output", type=Path, help="run folder (default: output.dir/<time>-<config name>)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("plugins", help="list installed plugins (imports none of them)")
    p.add_argument("--json", action="store_true", help="JSON list of {kind, name, distribution, version, status}")
    p.add_argument("--check", action="store_true", help="also import every plugin to report import errors")
    p.set_defaults(func=_cmd_plugins)

    p = sub.add_parser("config", help="check or show a config")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    c = csub.add_parser("check", help="validate a config (exit 0 or 2)")
    add_config_arguments(c)
    c.set_defaults(func=_cmd_config_check)
    c = csub.add_parser("show", help="print the fully resolved config with defaults, as YAML")
    add_config_arguments(c)
    c.set_defaults(func=_cmd_config_show)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    # Built-in commands: every module of mononav_core.commands with add_command().
    from . import commands

    for mod in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{mod.name}")
        if hasattr(module, "add_command"):
            module.add_command(sub)

    if with_plugin_commands:
        _add_plugin_commands(sub, registry if registry is not None else _registry())
    return parser


def _add_plugin_commands(sub, registry) -> None:
    """Commands from hook plugins; a broken hook plugin is reported (one line) and skipped here
    so that the other commands stay usable (``mononav run`` still refuses to run with it)."""
    import pluggy

    from .hooks import MonoNavHookSpec, PROJECT

    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(MonoNavHookSpec)
    for info in registry.infos("hooks"):
        try:
            pm.register(registry.load("hooks", info.name), name=info.name)
        except MonoNavError as exc:
            print(f"mononav: warning: {exc}; its commands are unavailable", file=sys.stderr)
    pm.hook.mononav_add_commands(subparsers=sub, registry=registry)


def _builtin_command_names(parser) -> set:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        # Built-in commands never import plugin modules; other words may be plugin commands.
        parser = build_parser(with_plugin_commands=False)
        first = next((a for a in argv if not a.startswith("-")), None)
        if first is None or first not in _builtin_command_names(parser):
            parser = build_parser(with_plugin_commands=True)
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except MonoNavError as exc:
        print(f"mononav: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mononav: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
