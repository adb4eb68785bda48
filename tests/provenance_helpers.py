"""Checks of the provenance block every output carries (issue 26 item 9): MonoNav version, git
commit (when MonoNav runs from a checkout), date, command line and the resolved config's hash."""

from __future__ import annotations

import datetime as dt
import hashlib
import re
import subprocess
from pathlib import Path
from typing import Any, Optional

REPO = Path(__file__).resolve().parents[1]
KEYS = {"mononav_version", "git_commit", "date_utc", "command_line", "config_sha256"}


def file_sha256(path: Path) -> str:
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_commit(commit: Optional[str]) -> None:
    """A commit of this checkout (others commit while the tests run: HEAD descends from it, or is
    it), ``+dirty`` allowed; None only where MonoNav is not imported from a git checkout."""
    import mononav_core

    root = Path(mononav_core.__file__).resolve().parents[1]
    if not (root / ".git").exists():
        assert commit is None, commit
        return
    assert commit is not None and re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", commit), commit
    known = subprocess.run(["git", "-C", str(root), "merge-base", "--is-ancestor", commit.split("+")[0], "HEAD"],
                           capture_output=True, timeout=30)
    assert known.returncode == 0, (commit, known.stderr)


def check_provenance(prov: Any, command_line: str, since: dt.datetime, config_sha256: Optional[str]) -> None:
    """``prov`` is the whole block: this MonoNav's version, a commit of this checkout, a UTC date
    between ``since`` and now, the command line as typed and the expected config hash."""
    from mononav_core import __version__

    assert isinstance(prov, dict) and set(prov) == KEYS, prov
    assert prov["mononav_version"] == __version__
    check_commit(prov["git_commit"])
    date = dt.datetime.fromisoformat(prov["date_utc"])
    assert date.utcoffset() == dt.timedelta(0), prov["date_utc"]
    assert since.replace(microsecond=0) <= date <= dt.datetime.now(dt.timezone.utc), (since, prov["date_utc"])
    assert prov["command_line"] == command_line
    assert prov["config_sha256"] == config_sha256 and re.fullmatch(r"sha256:[0-9a-f]{64}", config_sha256 or ""), prov


def utc_now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)
