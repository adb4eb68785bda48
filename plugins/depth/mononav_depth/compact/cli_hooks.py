"""Hook plugin ``train-depth-cli``: adds ``mononav train-depth CONFIG [--set k=v] [--resume] [--teacher NAME]``.

Loaded whenever the CLI starts, so it imports nothing heavy; the training lives in
:mod:`mononav_depth.compact.training.trainer` (torch is imported only when the command runs).
"""

from __future__ import annotations

import shlex
import sys

from mononav_core.hooks import hookimpl


def _run(args) -> int:
    from pathlib import Path

    from .training.config import load_train_config
    from .training.trainer import train_depth

    overrides = list(args.overrides)
    if args.teacher:
        overrides.append(f"teacher={{type: {args.teacher}}}" if ":" not in args.teacher else f"teacher={args.teacher}")
    if args.out is not None:
        overrides.append(f"output.dir={args.out.resolve()}")
    config = load_train_config(args.config, overrides)
    command = "mononav " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and "mononav" in sys.argv[0] else ""
    result = train_depth(config, Path(args.config).resolve().parent, resume=args.resume, command_line=command)
    best = result.best or {}
    print(f"steps={result.steps} best_val_delta1={best.get('delta1', float('nan')):.3f} "
          f"best_val_rel={best.get('rel', float('nan')):.3f} best_val_rmse_m={best.get('rmse_m', float('nan')):.3f}")
    print(f"outputs: {result.out_dir}" + (f"  (model: {result.model_dir})" if result.model_dir else ""))
    return 0


@hookimpl
def mononav_add_commands(subparsers, registry):
    from pathlib import Path

    parser = subparsers.add_parser(
        "train-depth", help="train the compact metric depth network on recordings with depth (or teacher labels)"
    )
    from mononav_core.cli import add_config_arguments

    add_config_arguments(parser)
    parser.add_argument("--resume", action="store_true", help="continue the run in output.dir from its checkpoint")
    parser.add_argument("--out", type=Path, default=None, help="training folder (overrides output.dir)")
    parser.add_argument("--teacher", default=None, metavar="DEPTH_PLUGIN",
                        help="label recordings without depth with this depth plugin (e.g. depth-anything; its "
                        "parameters via --set teacher.checkpoint=...)")
    parser.set_defaults(func=_run)
