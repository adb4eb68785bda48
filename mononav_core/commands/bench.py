"""Registers ``mononav bench`` (the implementation lives in mononav_core.bench)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..cli import CommandSet


def add_command(subparsers: CommandSet) -> None:
    from ..bench.cli import add_bench_command

    add_bench_command(subparsers)
