"""Read a recording back with Rerun's own CLI (``python -m rerun rrd verify / print``).

rerun-sdk 0.46 has no ``rerun.dataframe`` any more; its CLI is what reads an .rrd the way the
viewer will. Tests and ``bench_viewer.py`` use this to check what a run wrote.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

_CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows \(.*?\) - (\S+) - ")


def _rerun(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    # CI set for the child: Rerun's own switch that keeps its CLI from recording usage analytics.
    env = dict(os.environ, CI=os.environ.get("CI") or "1")
    return subprocess.run([sys.executable, "-m", "rerun", *args], capture_output=True, text=True,
                          timeout=timeout_s, env=env, stdin=subprocess.DEVNULL)


def verify(path) -> str:
    """``rerun rrd verify``: its message; RuntimeError with its output when it fails."""
    out = _rerun("rrd", "verify", str(Path(path)))
    if out.returncode != 0:
        raise RuntimeError(f"rerun rrd verify {path}: exit {out.returncode}: {(out.stderr or out.stdout).strip()[-500:]}")
    return (out.stdout + out.stderr).strip()


def properties(path, name: str = "mononav") -> dict[str, str]:
    """The recording property ``name`` (``/__properties/NAME``) as {field: text}, read from
    ``rerun rrd print -vvv --transposed``. Rerun's table cuts a cell after 100 characters (it
    then ends in "…"): a long command line comes back as its start."""
    entity = f"/__properties/{name}"
    out = _rerun("rrd", "print", "-vvv", "--transposed", "--entity", entity, str(Path(path)))
    if out.returncode != 0:
        raise RuntimeError(f"rerun rrd print {path}: exit {out.returncode}: {(out.stderr or out.stdout).strip()[-500:]}")
    found: dict[str, str] = {}
    for line in out.stdout.splitlines():
        if "┆" not in line:
            continue
        key, _, value = (part.strip(" │") for part in line.partition("┆"))
        if key and key != "RowId" and value.startswith("["):  # a cut cell lost its "]"
            found[key] = value[1:-1] if value.endswith("]") else value[1:]
    return found


def entity_rows(path) -> Counter:
    """Rows per entity path (``/world/plan/candidates`` ...) summed over the recording's chunks,
    as ``rerun rrd print`` lists them (the blueprint's own entities included)."""
    out = _rerun("rrd", "print", str(Path(path)))
    if out.returncode != 0:
        raise RuntimeError(f"rerun rrd print {path}: exit {out.returncode}: {(out.stderr or out.stdout).strip()[-500:]}")
    rows: Counter = Counter()
    for line in out.stdout.splitlines():
        m = _CHUNK.match(line.strip())
        if m:
            rows[m.group(2)] += int(m.group(1))
    return rows
