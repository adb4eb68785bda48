"""Helpers and paths shared by the core tests (importable: tests/ is on pytest's pythonpath)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TOY_SITE = REPO / "tests" / "thirdparty" / "site"
SHARED = REPO.parent / "shared"
DEMO = SHARED / "datasets" / "mononav-demo-hallway"
def run_cli(*args, toy=True, cwd=None, timeout=300):
    """Run ``python -m mononav_core.cli ARGS`` in a subprocess; returns CompletedProcess."""
    env = dict(os.environ)
    if toy:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(TOY_SITE), env.get("PYTHONPATH")]))
    return subprocess.run([sys.executable, "-m", "mononav_core.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


def run_in_child_pytest(test_file: str, function: str, tmp_path: Path, timeout: int = 600) -> None:
    """Run ``function`` of ``test_file`` (a test body with the usual fixtures, not named test_*)
    in a child pytest process and fail with its output unless it passes. For tests that send a
    real SIGINT to their own process: in a pytest-xdist worker that ended the worker under load."""
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}  # e.g. -n 2 would need xdist
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
                           "-o", f"python_functions={function}", "--basetemp", str(tmp_path / "child"),
                           f"{test_file}::{function}"], capture_output=True, text=True, cwd=REPO, env=env,
                          timeout=timeout)
    assert done.returncode == 0, (done.returncode, done.stdout[-4000:], done.stderr[-2000:])
    assert "1 passed" in done.stdout, done.stdout[-2000:]


def write_toy_config(folder: Path, **sections) -> Path:
    """A toy config file in ``folder``; keyword sections override the defaults."""
    import yaml

    data = {
        "seed": 3,
        "vehicle": {"type": "toy-corridor"},
        "depth": {"type": "toy-truth"},
        "map": {"type": "toy-points"},
        "planner": {"type": "toy-straight"},
        "run": {"warm_start_plans": 1, "max_time_s": 30},
        "output": {"dir": "runs"},
    }
    for k, v in sections.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    path = Path(folder) / "toy.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
