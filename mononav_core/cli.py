"""The ``mononav`` command line.

User mistakes (bad config, unknown plugin, bad input file) print ONE line and exit 2; a run
that fails mid-flight exits 1 after landing and saving; Ctrl-C exits 130.
"""

from __future__ import annotations

import os as _os
import signal as _signal
import sys as _sys


def _quit_while_starting(signum: int, frame: object) -> None:  # runs only in the short window before main()
    """A signal while Python still imports the CLI: nothing has started, so leave at once with
    one line and the signal's status instead of an import traceback."""
    _sys.stderr.write(f"mononav: interrupted by {_signal.Signals(signum).name} while starting\n")
    _sys.stderr.flush()
    _os._exit(128 + signum)


def _started_as_cli(argv0: str) -> bool:
    """The ``mononav`` script or ``python -m mononav_core``; not another program's ``__main__.py``
    (``python -m pytest`` importing the CLI must keep its own Ctrl-C)."""
    path = _os.path.normpath(argv0)
    return _os.path.basename(path) == "mononav" or path.endswith(_os.path.join("mononav_core", "__main__.py"))


_STARTING_AS_CLI = __name__ == "__main__" or _started_as_cli(_sys.argv[0] if _sys.argv else "")
if _STARTING_AS_CLI:
    for _s in (_signal.SIGINT, _signal.SIGTERM, getattr(_signal, "SIGHUP", None)):
        if _s is not None:
            _signal.signal(_s, _quit_while_starting)


def _end_starting_window() -> None:
    """From main() on, signals behave normally (KeyboardInterrupt, or the run's SignalGuard)."""
    if not _STARTING_AS_CLI:
        return
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    for _s in (_signal.SIGTERM, getattr(_signal, "SIGHUP", None)):
        if _s is not None and _signal.getsignal(_s) is _quit_while_starting:
            _signal.signal(_s, _signal.SIG_DFL)


import argparse
import importlib
import json
import logging
import os
import pkgutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, TextIO

from . import __version__

from .cli_commands import CommandSet, add_config_arguments, add_plugin_commands
from .errors import MonoNavError
from .plugins import DISABLE_ENV, KINDS

if TYPE_CHECKING:
    from .plugins import PluginRegistry

__all__ = ["main", "build_parser", "add_config_arguments", "plugin_registry", "CommandSet", "add_plugin_commands", "EXIT_RUN_ERROR", "EXIT_INTERRUPTED", "EXIT_BROKEN_PIPE"]

EXIT_RUN_ERROR = 1
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a killed writer

log = logging.getLogger(__name__)


def plugin_registry(args: Optional[argparse.Namespace] = None) -> PluginRegistry:
    """The registry of installed plugins, less those switched off by ``MONONAV_DISABLE_PLUGINS``
    and the global ``--disable-plugin`` flags of ``args`` (the parsed command line a command's
    function receives). Public: what every command, built in or from a plugin, should use."""
    from .plugins import DISABLE_ENV, PluginRegistry, parse_disabled

    flags = getattr(args, "disable_plugin", None) or []
    return PluginRegistry(disabled=parse_disabled(os.environ.get(DISABLE_ENV), *flags))


_registry = plugin_registry  # the old private name, kept for code written against it


def _cmd_run(args: argparse.Namespace) -> int:
    from .config import load_config
    from .runner import execute_run, new_run_dir
    from .progress import ProgressLines, progress_mode
    from .signals import RunInterrupted, SignalGuard, exit_status_for

    # SIGINT, SIGTERM and SIGHUP end the run the safe way (hover, land, save) from here on.
    with SignalGuard() as signals:
        try:
            registry = plugin_registry(args)
            overrides = list(args.overrides)
            if args.viewer:
                name, _, mode = args.viewer.partition(":")
                overrides.append("viewer=" + json.dumps({"type": name, **({"mode": mode} if mode else {})}))
            config = load_config(args.config, registry, overrides)
            out = Path(args.output) if args.output else new_run_dir(config, overrides, args.name)
            # On a terminal the tqdm line; off one (a log file, CI) plain lines every few seconds and on each event.
            mode = progress_mode(config.output.progress)
            summary, run = execute_run(config, registry, out, progress=mode == "bar", signals=signals,
                                       overwrite=args.overwrite, extra_plugins=[ProgressLines()] if mode == "lines" else ())
        except RunInterrupted as exc:  # before the vehicle started: nothing to land
            print(f"mononav: interrupted by {exc.signal_name} before the run started", file=sys.stderr)
            return exit_status_for(exc.signal_name)
        except MemoryError:
            print("mononav: error: out of memory while preparing the run (lower the config's sizes)", file=sys.stderr)
            return EXIT_RUN_ERROR
    keys = ("outcome", "progress_to_goal", "collisions", "min_true_clearance_m", "distance_m", "frames", "replans", "sim_time_s", "wall_time_s")
    print(" ".join(f"{k}={summary.get(k)}" for k in keys))
    from .collision_monitor import describe_report

    print(describe_report(summary.get("collision_monitor")))
    if summary.get("reason"):
        print(f"reason: {summary['reason']}")
    print(f"outputs: {out}")
    rrd = out / "flight.rrd"
    if config.viewer is not None and rrd.is_file():
        log.info("wrote %s (the viewer's recording, %.1f MB)", rrd, rrd.stat().st_size / 1e6)
    # A failed landing 3, an error 1, a signal (also one deferred while landing and saving: everything
    # is saved, and the status still tells the caller the process was asked to stop), a hook failing at run end 1.
    from .outcomes import run_exit_status

    status, line = run_exit_status(summary, signals.first_signal)
    if line:
        print(line, file=sys.stderr)
    return status


def _plugin_rows(registry: PluginRegistry, kind: Optional[str] = None, check: bool = False) -> list[dict[str, Any]]:
    from .hooks import declared_hooks, implemented_hooks

    rows = []
    for info in registry.infos(kind, include_disabled=True):
        row = info.as_dict()
        if registry.is_disabled(info):
            row["status"] = "disabled"
            rows.append(row)
            continue
        problem = registry.conflict(info.kind, info.name) or info.locate_problem()
        loaded = None
        if problem is None and check:
            try:
                loaded = registry.load(info.kind, info.name)
            except MonoNavError as exc:
                problem = str(exc)
        if info.kind == "hooks" and problem is None:
            if loaded is not None:  # imported (--check): exactly what pluggy will see
                row["hooks"] = implemented_hooks(loaded)
            else:  # listing imports nothing: read the module's source
                path = info.module_file()
                attr = info.value.split(":", 1)[1] if ":" in info.value else None
                found = declared_hooks(path, attr) if path is not None else None
                if found is not None:
                    row["hooks"] = found
        row["status"] = "ok" if problem is None else ("conflict" if registry.conflict(info.kind, info.name) else "broken")
        if problem:
            row["problem"] = problem
        rows.append(row)
    return rows


def _cmd_plugins(args: argparse.Namespace) -> int:
    rows = _plugin_rows(plugin_registry(args), args.kind, args.check)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    headers = ["kind", "name", "distribution", "version", "status", "value"]
    widths = {h: max(len(h), *(len(str(r.get(h, ""))) for r in rows)) if rows else len(h) for h in headers}
    print("  ".join(h.upper().ljust(widths[h]) for h in headers))
    for r in rows:
        print("  ".join(str(r.get(h, "")).ljust(widths[h]) for h in headers))
        if "hooks" in r:
            print(f"    hooks: {', '.join(r['hooks']) or '(none)'}")
        if r.get("problem"):
            print(f"    ! {r['problem']}")
    return 0


def _cmd_config_check(args: argparse.Namespace) -> int:
    from .config import load_config

    config = load_config(args.config, plugin_registry(args), args.overrides)
    print(f"{config.source}: ok")
    return 0


def _cmd_config_show(args: argparse.Namespace) -> int:
    from .config import describe_config, format_description, load_config

    config = load_config(args.config, plugin_registry(args), args.overrides)
    if getattr(args, "describe", False):
        sys.stdout.write(format_description(describe_config(config)))
    else:
        sys.stdout.write(config.to_yaml())
    return 0


def _add_global_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--disable-plugin", dest="disable_plugin", action="append", default=[], metavar="NAME",
                        help=f"switch off an installed plugin (entry-point or distribution name; repeatable, "
                             f"comma-separated; also the {DISABLE_ENV} environment variable)")
    parser.add_argument("--log-level", dest="log_level", default="warning", type=str.lower,
                        choices=["debug", "info", "warning", "error"], help="diagnostics on stderr (default warning)")


def _build(registry: Optional[PluginRegistry] = None,
           with_plugin_commands: bool = False) -> tuple[argparse.ArgumentParser, CommandSet]:
    """(parser, its CommandSet): the built-in commands, and the plugins' when asked."""
    parser = argparse.ArgumentParser(prog="mononav", description="MonoNav: monocular navigation for small robots")
    parser.add_argument("--version", action="version", version=f"mononav {__version__}")
    _add_global_arguments(parser)
    commands = CommandSet(parser)

    p = commands.add_parser("run", help="fly a config (simulator or robot) and write a run folder")
    add_config_arguments(p)
    p.add_argument("--output", type=Path, help="run folder (default: output.dir/<time>-<what ran>: the config name "
                   "and the --set keys, or --name)")
    p.add_argument("--name", help="what the default run folder is called after its time stamp "
                   "(default: the config name plus the overridden keys, e.g. default+planner.min_clearance_m=0.3)")
    p.add_argument("--overwrite", action="store_true",
                   help="with --output: replace the previous run in that folder (default: refuse a non-empty folder)")
    p.add_argument("--viewer", metavar="NAME[:MODE]",
                   help="watch the run with a viewer plugin, e.g. rerun or rerun:save (same as --set 'viewer={type: NAME, mode: MODE}')")
    p.set_defaults(func=_cmd_run)

    p = commands.add_parser("plugins", help="list installed plugins (imports none of them)")
    p.add_argument("--json", action="store_true", help="JSON list of {kind, name, distribution, version, status}")
    p.add_argument("--check", action="store_true", help="also import every plugin to report import errors")
    p.add_argument("--kind", choices=[*KINDS, "hooks"], help="list only plugins of this kind")
    p.set_defaults(func=_cmd_plugins)

    p = commands.add_parser("config", help="check, show or describe a config")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    c = csub.add_parser("check", help="validate a config (exit 0 or 2)")
    add_config_arguments(c)
    c.set_defaults(func=_cmd_config_check)
    c = csub.add_parser("show", help="print the fully resolved config with defaults, as YAML")
    add_config_arguments(c)
    c.add_argument("--describe", action="store_true",
                   help="each key with its value, unit, range and description instead of YAML")
    c.set_defaults(func=_cmd_config_show)
    c = csub.add_parser("describe", help="each key of the resolved config with its value, unit, range and description")
    add_config_arguments(c)
    c.set_defaults(func=_cmd_config_show, describe=True)
    config_parser = p

    def _config_help(args: argparse.Namespace) -> int:
        config_parser.print_help()
        return 2

    p.set_defaults(func=_config_help)

    # Built-in commands: every module of mononav_core.commands with add_command().
    from . import commands as builtin

    for mod in sorted(pkgutil.iter_modules(builtin.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{builtin.__name__}.{mod.name}")
        if hasattr(module, "add_command"):
            module.add_command(commands)

    if with_plugin_commands:
        add_plugin_commands(commands, registry if registry is not None else plugin_registry())
    return parser, commands


def build_parser(with_plugin_commands: bool = True, registry: Optional[PluginRegistry] = None) -> argparse.ArgumentParser:
    """The parser; ``with_plugin_commands`` imports hook plugins to add their subcommands."""
    return _build(registry, with_plugin_commands)[0]


_add_plugin_commands = add_plugin_commands  # the old private name


def _split_global_arguments(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """The global flags, wherever they stand (``mononav run x.yaml --disable-plugin y`` too)."""
    pre = argparse.ArgumentParser(add_help=False, allow_abbrev=False)  # never swallow a command's --log...
    _add_global_arguments(pre)
    cut = argv.index("--") if "--" in argv else len(argv)
    known, rest = pre.parse_known_args(argv[:cut])
    return known, rest + argv[cut:]


class _StderrHandler(logging.StreamHandler[TextIO]):
    """Writes to the current ``sys.stderr`` (not the one at creation: tests swap it)."""

    @property
    def stream(self) -> TextIO:
        return sys.stderr

    @stream.setter
    def stream(self, value: TextIO) -> None:
        pass

    def format(self, record: logging.LogRecord) -> str:
        return f"mononav: {record.levelname.lower()}: {record.getMessage()}"


def _plugin_log_roots() -> list[str]:
    """The top-level packages of the installed plugins (their ``logging.getLogger(__name__)``
    loggers), read from the entry points' metadata: nothing is imported."""
    from importlib import metadata as md

    from .plugins import HOOK_GROUP, group_of

    names = set()
    for group in [*(group_of(k) for k in KINDS), HOOK_GROUP]:
        try:
            found = md.entry_points(group=group)
        except Exception:  # broken metadata is reported by the registry, not here
            continue
        for ep in found:
            top = ep.value.split(":", 1)[0].split(".", 1)[0].strip()
            if top and top != "mononav_core":
                names.add(top)
    return sorted(names)


def _configure_logging(level: str) -> None:
    """``--log-level``: the diagnostics of the core (logger ``mononav_core``, e.g. the run's story
    at ``info``, mononav_core/episode/story.py) and of the installed plugins' packages, as
    ``mononav: LEVEL: ...`` on stderr."""
    roots = ["mononav_core"]
    if level in ("debug", "info"):
        roots += _plugin_log_roots()  # at warning and above Python's last-resort handler shows theirs already
    for name in roots:
        root = logging.getLogger(name)
        root.setLevel(getattr(logging, level.upper()))
        if not any(isinstance(h, _StderrHandler) for h in root.handlers):
            # Records still propagate: an application's (or pytest's) own root handlers see them too.
            root.addHandler(_StderrHandler())
    # A later, quieter call (tests run main() again) quiets the plugin loggers an earlier one raised.
    for name, logger in list(logging.Logger.manager.loggerDict.items()):
        if name not in roots and "." not in name and isinstance(logger, logging.Logger) and any(
                isinstance(h, _StderrHandler) for h in logger.handlers):
            logger.setLevel(getattr(logging, level.upper()))


def main(argv: Optional[list[str]] = None) -> int:
    _end_starting_window()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        try:
            flags, argv = _split_global_arguments(argv)
        except SystemExit as exc:  # a bad --log-level: argparse printed its one line
            return int(exc.code or 2)
        _configure_logging(flags.log_level)
        # Built-in commands never import plugin modules; other words may be plugin commands
        # (added to the same parser: it is built once).
        parser, commands = _build()
        first = next((a for a in argv if not a.startswith("-")), None)
        registry = None
        if first is None or first not in commands.names():
            registry = plugin_registry(flags)
            add_plugin_commands(commands, registry)
        args = parser.parse_args(argv)
        args.disable_plugin, args.log_level = flags.disable_plugin, flags.log_level
        if getattr(args, "registry", None) is None and registry is not None:
            args.registry = registry  # plugin commands: the installed plugins, --disable-plugin applied
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below
        return status
    except MonoNavError as exc:
        print(f"mononav: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mononav: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # `mononav plugins | head`: the reader left. Python's documented remedy: point stdout at
        # devnull so the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
