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
