"""Hook plugin ``rerun-view`` (entry point ``mononav.hooks``): adds ``mononav view``.

Loaded whenever the CLI starts, so it imports only argparse-level code; recording a run is the
``rerun`` viewer's job (:mod:`mononav_rerun.viewer`, entry point ``mononav.viewers``).
"""

from __future__ import annotations

from mononav_core.hooks import hookimpl


@hookimpl
def mononav_add_commands(subparsers, registry):
    from .command import add_view_command

    add_view_command(subparsers)
