"""Registers ``mononav bench`` (the implementation lives in mononav_core.bench)."""

from __future__ import annotations


def add_command(subparsers) -> None:
    from ..bench.cli import add_bench_command

    add_bench_command(subparsers)
