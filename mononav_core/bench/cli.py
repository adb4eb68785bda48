"""The ``mononav bench`` command: ``mononav bench SUITE.yaml ...`` and ``mononav bench report DIR``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ConfigError

EXIT_EPISODE_ERRORS = 1
EXIT_INTERRUPTED = 130


def add_bench_command(subparsers) -> None:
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


def cmd_bench(args) -> int:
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
    from .execute import run_suite
    from .report import write_reports
    from .suite import load_suite

    suite = load_suite(args.suite, check=False).with_variants(args.variant)
    suite.check()
    out = args.out if args.out is not None else Path("runs") / f"bench-{suite.name}"
    where = f"cluster {args.address}" if args.address else ("this process" if args.workers == 0 else
                                                           f"local Ray, {args.workers or 'all'} CPUs")
    print(f"{suite.name}: {len(suite.episodes)} episodes ({len(suite.cases)} cases x seeds x {len(suite.variants)} variants) on {where} -> {out}",
          file=sys.stderr)
    rows, interrupted = run_suite(suite, out, workers=args.workers, address=args.address, resume=args.resume,
                                  keep_runs=args.keep_runs, progress=not args.no_progress)
    if interrupted:
        print(f"mononav: interrupted; {len(rows)} of {len(suite.episodes)} episodes kept in {out}/episodes.jsonl "
              f"(finish with --resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    write_reports(out, png=not args.no_png)
    _print_overview(out)
    errors = sum(1 for r in rows if r.get("outcome") == "error")
    if errors:
        print(f"mononav: {errors} of {len(rows)} episodes ended in error (see {out}/report.md)", file=sys.stderr)
        return EXIT_EPISODE_ERRORS
    return 0


def cmd_report(out: Path, png: bool = True) -> int:
    from .report import write_reports

    write_reports(out, png=png)
    _print_overview(out)
    return 0


def _print_overview(out: Path) -> None:
    import json

    report = json.loads((Path(out) / "report.json").read_text())
    for scope, title in (("navigable", "navigable"), ("dead_end", "dead end")):
        for r in report.get(scope, {}).get("rows", []):
            if r["case"] != "all":
                continue
            if scope == "navigable":
                print(f"{title:<10} {r['variant']:<20} n={r['episodes']:<4} goal={r['goal']['rate']:.2f} "
                      f"collision={r['collision']['rate']:.2f} stop={r['stop']['rate']:.2f} error={r['error']['rate']:.2f} "
                      f"progress={r['progress']['mean'] if r['progress']['mean'] is not None else float('nan'):.3f}")
            else:
                print(f"{title:<10} {r['variant']:<20} n={r['episodes']:<4} correct stop={r['correct_stop']['rate']:.2f} "
                      f"collision={r['collision']['rate']:.2f} error={r['error']['rate']:.2f}")
    print(f"reports: {Path(out) / 'report.md'} (.csv .json" + (" .png)" if (Path(out) / "report.png").exists() else ")"))
