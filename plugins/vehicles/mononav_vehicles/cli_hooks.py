"""Hook plugin ``training-data-cli``: adds ``mononav record-training-data CONFIG --out DIR ...``.

Loaded whenever the CLI starts, so it imports nothing heavy; the command's work lives in
:mod:`mononav_vehicles.training_data`.
"""

from __future__ import annotations

from mononav_core.hooks import hookimpl


@hookimpl
def mononav_add_commands(subparsers, registry):
    from .training_data import add_command

    add_command(subparsers, registry)
