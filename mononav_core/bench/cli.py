"""The ``mononav bench`` command: ``mononav bench SUITE.yaml ...`` and ``mononav bench report DIR``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError, InputError

if TYPE_CHECKING:
    from ..cli import CommandSet
    from ..signals import SignalGuard

EXIT_EPISODE_ERRORS = 1
EXIT_INTERRUPTED = 130


def add_bench_command(subparsers: CommandSet) -> None:
    p = subparsers.add_parser(
        "bench",
        help="fly a benchmark suite (worlds x seeds x variants) on Ray; `bench report DIR` rewrites its reports",
        description="Fly every episode of SUITE.yaml (one Ray task each), stream them to DIR/episodes.jsonl and write "
                    "DIR/report.{md,csv,json,png}.  `mononav bench report DIR` recomputes the reports from the jsonl alone.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("suite", metavar="SUITE.yaml", help="a suite file (or the word 'report' followed by DIR)")
    p.add_argument("report_dir", nargs="?", metavar="DIR", help=argparse.SUPPRESS)
    p.add_argument("--workers", type=int, metavar="N",
                   help="local Ray CPUs (default: all cores); 0 flies the episodes in this process without Ray")
    p.add_argument("--address", metavar="ADDR", help="join a running Ray cluster: 'auto' or HOST:PORT (instead of a local instance)")
    p.add_argument("--out", type=Path, metavar="DIR", help="results folder (default: runs/bench-<suite name>)")
    p.add_argument("--resume", action="store_true", help="fly only the episodes DIR/episodes.jsonl does not hold yet")
    p.add_argument("--variant", action="append", default=[], metavar="NAME[:KEY=VALUE;...]",
                   help="fly only this variant of the suite, or define one from --set overrides separated by ';' (repeatable)")
    p.add_argument("--keep-runs", action="store_true", help="also write each episode's full run folder under DIR/runs/")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-png", action="store_true", help="skip report.png")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    if args.suite == "report" and not Path("report").is_file():
        if args.report_dir is None:
            raise ConfigError("bench report: expected the results folder, e.g. mononav bench report runs/bench-standard")
        return cmd_report(Path(args.report_dir), png=not args.no_png)
    if args.report_dir is not None:
        raise ConfigError(f"bench: unexpected argument {args.report_dir!r}; expected `mononav bench SUITE.yaml` or `mononav bench report DIR`")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers {args.workers}: expected 0 (in this process) or a positive number of CPUs")
    if args.address and args.workers:
        raise ConfigError("--workers and --address: a cluster brings its own CPUs; give one of them")
    from ..signals import RunInterrupted, SignalGuard, exit_status_for
    from . import cluster
    from .execute import OutLock, claim_out_dir, run_suite
    from .report import write_reports
    from .suite import load_suite

    suite = load_suite(args.suite, check=False).with_variants(args.variant)
    suite.check()
    target = cluster.resolve(args.workers, args.address)
    out = args.out if args.out is not None else Path("runs") / f"bench-{suite.name}"
    claim_out_dir(out)
    # SIGINT, SIGTERM and SIGHUP: the episodes in flight land and save, the finished rows stay,
    # Ray ends with the command; exit 130 / 143 / 129.
    with SignalGuard() as signals:
        try:
            with OutLock(out):
                print(f"{suite.name}: {len(suite.episodes)} episodes ({len(suite.cases)} cases x seeds x "
                      f"{len(suite.variants)} variants) on {target.describe()} -> {out}", file=sys.stderr)
                rows, interrupted = run_suite(suite, out, resume=args.resume, keep_runs=args.keep_runs,
                                              progress=not args.no_progress, signals=signals, lock=False, target=target)
                if interrupted:
                    print(f"mononav: interrupted{_by(signals)}; {len(rows)} of {len(suite.episodes)} episodes kept in "
                          f"{out}/episodes.jsonl (finish with --resume)", file=sys.stderr)
                    return exit_status_for(signals.first_signal)
                write_reports(out, png=not args.no_png)
        except RunInterrupted as exc:  # before or after the flying: nothing in flight
            print(f"mononav: interrupted by {exc.signal_name}; {out}/episodes.jsonl keeps every finished episode",
                  file=sys.stderr)
            return exit_status_for(exc.signal_name)
    _print_overview(out)
    errors = sum(1 for r in rows if r.get("outcome") == "error")
    if errors:
        print(f"mononav: {errors} of {len(rows)} episodes ended in error (see {out}/report.md)", file=sys.stderr)
        return EXIT_EPISODE_ERRORS
    if signals.received:
        return exit_status_for(signals.first_signal)
    return 0


def _by(signals: SignalGuard) -> str:
    return f" by {signals.first_signal}" if signals.first_signal else ""


def cmd_report(out: Path, png: bool = True) -> int:
    from .report import write_reports

    write_reports(out, png=png)
    _print_overview(out)
    return 0


OVERVIEW_RATES = (("goal", "goal"), ("stop", "stopped"), ("timeout", "timeout"), ("collision", "collision"), ("error", "error"))


def _print_overview(out: Path) -> None:
    """One line per variant and scope with every outcome class (goal, stopped, timeout,
    collision, error): an all-timeout run reads as timeouts, not as nothing."""
    import json

    from .execute import why

    path = Path(out) / "report.json"
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        reason = why(exc) if isinstance(exc, OSError) else "not JSON"
        raise InputError(f"{path}: cannot read the report just written ({reason})") from None
    for scope, title in (("navigable", "navigable"), ("dead_end", "dead end")):
        for r in report.get(scope, {}).get("rows", []):
            if r["case"] != "all":
                continue
            rates = " ".join(f"{label}={_rate(r.get(key))}" for key, label in OVERVIEW_RATES)
            if scope == "navigable":
                progress = r["progress"]["mean"]
                print(f"{title:<10} {r['variant']:<20} n={r['episodes']:<4} {rates} "
                      f"progress={progress if progress is not None else float('nan'):.3f}")
            else:
                print(f"{title:<10} {r['variant']:<20} n={r['episodes']:<4} correct_stop={_rate(r.get('correct_stop'))} {rates}")
    print(f"reports: {Path(out) / 'report.md'} (.csv .json" + (" .png)" if (Path(out) / "report.png").exists() else ")"))


def _rate(entry: object) -> str:
    rate = entry.get("rate") if isinstance(entry, dict) else None
    return "-" if rate is None else f"{rate:.2f}"
