"""The core stands alone: in a virtual environment holding the core and its dependencies but no
first-party plugin, `mononav plugins`, `config check` and a run with the third-party toy vehicle
(tests/thirdparty/) work, and no mononav-* distribution of this repository is importable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from core_helpers import REPO, TOY_SITE, write_toy_config

# Imports everything a toy run needs, then prints the top-level modules it loaded from outside
# the standard library (the core's dependencies, transitively, as this environment has them).
_COLLECT = r"""
import json, sys, sysconfig
from mononav_core.cli import main
rc = main(["run", sys.argv[1], "--output", sys.argv[2]])
import matplotlib.pyplot, imageio.v2, tqdm, cv2  # lazily imported by other commands
std = sysconfig.get_paths()["stdlib"]
tops = {}
for name, mod in list(sys.modules.items()):
    top = name.split(".")[0]
    f = getattr(mod, "__file__", None) or ""
    if "." in name or top.startswith("mononav") or not f or f.startswith(std) and "site-packages" not in f:
        continue
    tops[top] = f
print(json.dumps({"rc": rc, "modules": tops}))
"""


def _dependency_dir(folder: Path, modules: dict) -> Path:
    """A folder of links to the dependencies' packages (and their bundled .libs), nothing else."""
    deps = folder / "deps"
    deps.mkdir()
    sites = set()
    for top, file in modules.items():
        path = Path(file)
        src = path.parent if path.name.startswith("__init__.") else path
        sites.add(src.parent)
        if not (deps / src.name).exists():
            (deps / src.name).symlink_to(src)
    for site in sites:  # compiled wheels load shared libraries from <site>/<dist>.libs
        for libs in site.glob("*.libs"):
            if not (deps / libs.name).exists():
                (deps / libs.name).symlink_to(libs)
    return deps


@pytest.mark.slow
def test_core_alone_lists_checks_and_flies_a_third_party_vehicle(tmp_path):
    config = write_toy_config(tmp_path, output={"dir": str(tmp_path / "runs")})
    env = {**os.environ, "PYTHONPATH": str(TOY_SITE)}
    env.pop("MONONAV_DISABLE_PLUGINS", None)
    res = subprocess.run([sys.executable, "-c", _COLLECT, str(config), str(tmp_path / "probe")], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    probe = json.loads(res.stdout.strip().splitlines()[-1])
    assert probe["rc"] == 0

    venv = tmp_path / "venv"
    made = subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot create a virtual environment here: {made.stderr.strip()[:200]}")
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    deps = _dependency_dir(tmp_path, probe["modules"])
    (site / "mononav-test-deps.pth").write_text(str(deps) + "\n")
    # The core itself, built from this checkout (not editable) with no dependencies resolved.
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           "--target", str(site), str(REPO)], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr[-2000:]

    venv_env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "PYTHONPATH": str(TOY_SITE), "HOME": str(tmp_path),
                "MPLBACKEND": "Agg"}

    def mononav(*args):
        return subprocess.run([str(python), "-m", "mononav_core", *map(str, args)], env=venv_env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)

    alone = subprocess.run([str(python), "-c", "import importlib.util as u, mononav_core;"
                            "print(mononav_core.__file__);"
                            "print([m for m in ('mononav_depth', 'mononav_maps', 'mononav_planners', 'mononav_vehicles')"
                            " if u.find_spec(m)])"], env=venv_env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert alone.returncode == 0, alone.stderr
    core_file, found = alone.stdout.strip().splitlines()
    assert core_file.startswith(str(site)) and found == "[]", alone.stdout

    listing = mononav("plugins", "--json")
    assert listing.returncode == 0, listing.stderr
    rows = json.loads(listing.stdout)
    assert rows and {r["distribution"] for r in rows} == {"mononav-toy"}

    check = mononav("config", "check", config)
    assert check.returncode == 0 and "ok" in check.stdout, check.stderr

    out = tmp_path / "run"
    run = mononav("run", config, "--output", out)
    assert run.returncode == 0, run.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] in ("goal_reached", "stopped", "timeout") and summary["frames"] > 0
    assert summary["replans"] >= 1 and (out / "top_down.png").exists()
