"""Hook plugin ``primitives-cli``: adds ``mononav primitives CONFIG [--set k=v] --plot FILE.png``.

Loaded whenever the CLI starts, so it imports nothing heavy; the command's work lives in
:mod:`mononav_planners.library_plot`.
"""

from __future__ import annotations

from pathlib import Path

from mononav_core.hooks import hookimpl


def _run(args) -> int:
    from .library_plot import run_primitives_command

    return run_primitives_command(args)


@hookimpl
def mononav_add_commands(subparsers, registry):
    parser = subparsers.add_parser(
        "primitives", help="draw the motion-primitive library of a config's planner (primitives, horizon: paths and yaw rates)"
    )
    from mononav_core.cli import add_config_arguments  # CONFIG and --set, as for `mononav run`

    add_config_arguments(parser)
    parser.add_argument("--plot", type=Path, required=True, metavar="FILE.png", help="image to write")
    parser.set_defaults(func=_run)
