"""Where an output came from: MonoNav version, git commit (when MonoNav runs from a checkout),
date, command line and a hash of the resolved config. One block, the same keys everywhere: a run's
``summary.provenance``, replay.json / reconstruct.json, a bench's suite.json and report, the
Rerun recording's properties (docs/outputs.md)."""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

if TYPE_CHECKING:
    from ..config import RunConfig

__all__ = ["provenance", "provenance_for", "config_hash", "config_file_hash", "data_hash", "git_commit"]


def config_hash(config: RunConfig) -> str:
    """sha256 of the resolved config as the run folder's config.yaml holds it."""
    return "sha256:" + hashlib.sha256(config.to_yaml().encode("utf-8")).hexdigest()


def config_file_hash(path: str | os.PathLike[str]) -> str:
    """sha256 of a config.yaml as a run wrote it: the :func:`config_hash` of that run's config."""
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def data_hash(data: Any) -> str:
    """sha256 of JSON-able data in one canonical form (sorted keys, no spaces), for outputs made
    from more than one config (a bench suite)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()


@functools.lru_cache(maxsize=1)
def git_commit() -> Optional[str]:
    """The commit of the checkout MonoNav is imported from (``+dirty`` with local changes to
    tracked files), or None when it is not a git checkout (an installed wheel) or git is missing."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


def provenance(config: RunConfig, argv: Optional[list[str]] = None) -> dict[str, Any]:
    """The block for an output made with one resolved config (``argv``: default ``sys.argv``)."""
    return provenance_for(config_hash(config), argv)


def provenance_for(config_sha256: Optional[str], argv: Optional[list[str]] = None) -> dict[str, Any]:
    """The same block with the config hash given: :func:`data_hash` of a bench suite, a recorded
    run's own hash for a recording made from it, None where no config is known."""
    from .. import __version__

    argv = sys.argv if argv is None else argv
    return {
        "mononav_version": __version__,
        "git_commit": git_commit(),
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command_line": shlex.join([Path(argv[0]).name if argv else "python", *argv[1:]]) if argv else None,
        "config_sha256": config_sha256,
    }
