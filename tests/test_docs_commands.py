"""Every shell command shown in README.md and docs/*.md runs as written (issue 26).

The commands are the lines of the fenced ```bash / ```sh / ```shell / ```console blocks (in a
console block, the lines after ``$ ``). Each runs with bash in a scratch copy of the repository
root (``<tmp>/work/main``: configs/ and benchmarks/ copied, so ``runs/`` and every file a command
writes land in the scratch folder; everything else linked read-only) with HOME in the scratch
folder, no display and no Ray address. ``../shared`` is a read-only copy of the demo dataset when
this checkout has one (``/work/shared`` beside it), else the commands that need it skip saying so.

Three explicit tables, keyed by the exact command line (trailing ``# comment`` removed), say what
happens to a line other than "run it, expect exit 0":

- ``NOT_RUN``: needs hardware, a display, a network or many minutes; each with its reason.
- ``CONCRETE``: a synopsis line (placeholders such as RUN, DATASET, IMAGES..., NAME, ``[--opt]``)
  and the concrete commands run for it; ``{run}``, ``{dataset}``, ``{images}`` are filled in here.
- ``EXPECT``: a command whose documented result is not exit 0, with its exit status and a
  substring of its output.

A key that no longer matches a line in the docs fails ``test_every_table_key_is_a_documented_command``,
so a changed command cannot silently lose its special case. Commands that fly an episode,
reconstruct, replay or build a run are marked ``slow`` (still part of the default full run).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SHELL_TAGS = {"bash", "sh", "shell", "console"}
SHARED_DATASET = REPO.parent / "shared" / "datasets" / "mononav-demo-hallway"
COMMAND_TIMEOUT_S = 1200

# -- the tables ------------------------------------------------------------------------------------

NOT_RUN = {
    "pip install -r requirements-dev.txt":
        "network: installs from PyPI into the current environment (.ci/run runs it on a fresh machine)",
    "python -m pytest -n 2":
        "the whole test suite, of which this test is part (.ci/run runs it)",
    'python -m pytest -m "not slow" -n 2 -q':
        "the test suite's fast subset, of which this test is part",
    "python -m pytest plugins/planners/tests -q -n 2":
        "a part of this test suite (the full run covers it)",
    "mononav train-depth configs/train-depth.yaml":
        "many minutes, and needs the recordings of docs/training.md in runs/ (tests/test_training*.py "
        "and plugins/depth/tests train a small network end to end)",
    "mononav bench benchmarks/standard.yaml --out runs/bench":
        "many minutes: the standard suite is hundreds of episodes on Ray (tests/test_bench_run.py "
        "flies a small suite through the same command)",
    "mononav run configs/crazyflie.yaml":
        "hardware: a Crazyflie 2.1 with a Crazyradio and the camera's video receiver "
        "(plugins/vehicles/tests/test_crazyflie_*.py fly the vehicle against a fake radio link)",
    "mononav run configs/default.yaml --set run.max_time_s=12 --viewer rerun:spawn":
        "a display: opens the native Rerun viewer",
    "mononav run configs/default.yaml --set run.max_time_s=12 --viewer rerun:connect":
        "a running Rerun viewer to stream to",
    "mononav view DATASET --map map_occupied.ply --stride 2 --mode spawn":
        "a display: opens the native Rerun viewer",
    "OMP_NUM_THREADS=1 python bench/bench_planners.py":
        "a benchmark: minutes of timing on an otherwise idle machine (bench/ is not a test)",
    "mononav reconstruct /tmp/hall --output /tmp/hall-mv":
        "minutes: reconstructs all 91 frames of the demo flight (75-97 s on 2 shared cores, the doc's own "
        "figure); README's reconstruct and replay lines run the same commands on a run's first frames here",
    "mononav replay /tmp/hall-mv --use-recorded-depth":
        "minutes: replays all 91 frames over the reconstruction above (drawing each step and the MP4)",
    "mononav replay /tmp/hall --map /tmp/hall-mv/map --set planner.min_clearance_m=0.3 --no-draw":
        "minutes: needs the 91-frame reconstruction above first",
    "mononav reconstruct flight --use-recorded-depth":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and reconstructs them)",
    "mononav replay flight --no-video --output flight-replay":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and replays them)",
    "mononav reconstruct flight --depth-topic none --output flight-multiview":
        "a recorded ROS bag named flight (tests/test_datasets_rosbag.py writes bags and reconstructs them)",
}

CONCRETE = {
    "mononav plugins [--json] [--check]":
        ["mononav plugins", "mononav plugins --json", "mononav plugins --check"],
    "mononav reconstruct DATASET_OR_RUN --set 'depth={type: multiview}'":
        ["mononav reconstruct {run} --set 'depth={type: multiview}' --max-frames 8 --output runs/reconstructed"],
    "mononav replay RUN_OR_DATASET":
        ["mononav replay {dataset} --max-frames 8 --output runs/replayed"],
    "mononav export RUN --format mcap":
        ["mononav export {run} --format mcap"],
    "mononav calibrate IMAGES... --board chessboard --cols 9 --rows 6 --square-mm 25":
        ["mononav calibrate {images} --board chessboard --cols 9 --rows 6 --square-mm 25 --output runs/intrinsics.json"],
    "mononav view RUN_OR_DATASET":
        ["mononav view {run}"],
    "mononav --disable-plugin NAME run ...":
        ["mononav --disable-plugin mononav-rerun run configs/default.yaml --viewer rerun"],
    "mononav view RUN_FOLDER":
        ["mononav view {run}"],
    "mononav view RUN_FOLDER --rebuild":
        ["mononav view {run} --rebuild"],
    "mononav view DATASET --output demo.rrd":
        ["mononav view {dataset} --output demo.rrd"],
}

# Documented sequences: a command that reads what an earlier documented command wrote. The earlier
# one runs first (once per module: its own test reuses that run).
DEPENDS = {
    "mononav export runs/flight1 --output runs/flight1-again.mcap":
        "mononav export configs/default.yaml --fly --set run.max_time_s=10 --set output.record_views=true "
        "--run-output runs/flight1",
}

# Documented results other than exit 0: (exit status, a substring of stdout + stderr).
EXPECT = {
    "mononav --disable-plugin mononav-rerun run configs/default.yaml --viewer rerun": (2, "disabled"),
}

# Commands (after CONCRETE) that need the {run} fixture or fly, reconstruct or replay: slow.
SLOW_PATTERN = re.compile(
    r"\{run\}|\{dataset\}|^(\S+=\S+ )*mononav (run|eval-depth|reconstruct|replay|record-training-data|train-depth"
    r"|export \S+ --fly)\b")


# -- extraction ------------------------------------------------------------------------------------

@dataclass
class DocCommand:
    text: str
    where: list[str] = field(default_factory=list)


def strip_comment(line: str) -> str:
    """``line`` without a trailing shell comment (a ``#`` outside quotes, at the start or after a blank)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip()
    return line.rstrip()


def fenced_blocks(path: Path):
    """(tag, [(line number, text)]) for every fenced block of a Markdown file."""
    fence = None
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        stripped = line.strip()
        if fence is None:
            m = re.match(r"^(```+|~~~+)\s*([\w+-]*)", stripped)
            if m:
                fence, tag, body = m.group(1), m.group(2).lower(), []
        elif stripped.startswith(fence) and not stripped[len(fence):].strip():
            yield tag, body
            fence = None
        else:
            body.append((number, line))


def commands_in(path: Path):
    """(line number, command) for each shell command in ``path``'s shell blocks."""
    for tag, body in fenced_blocks(path):
        if tag not in SHELL_TAGS:
            continue
        pending, start = "", None
        for number, line in body:
            text = line.strip()
            if tag == "console":
                if pending:
                    pass
                elif text.startswith("$ "):
                    text = text[2:]
                else:
                    continue
            if not pending and (not text or text.startswith("#")):
                continue
            start = start or number
            if text.endswith("\\"):
                pending += text[:-1].rstrip() + " "
                continue
            command = strip_comment(pending + text)
            pending = ""
            if command:
                yield start, command
            start = None


def documented_commands() -> dict[str, DocCommand]:
    found: dict[str, DocCommand] = {}
    for path in DOC_FILES:
        for number, command in commands_in(path):
            found.setdefault(command, DocCommand(command)).where.append(f"{path.relative_to(REPO)}:{number}")
    return found


DOCUMENTED = documented_commands()


def concrete(command: str) -> list[str]:
    return CONCRETE.get(command, [command])


def is_slow(command: str) -> bool:
    return any(SLOW_PATTERN.search(c) for c in concrete(command)) or (command in DEPENDS and is_slow(DEPENDS[command]))


def params():
    for command, doc in DOCUMENTED.items():
        marks = [pytest.mark.slow] if command not in NOT_RUN and is_slow(command) else []
        yield pytest.param(command, id=f"{doc.where[0]}:{command[:60]}", marks=marks)


# -- the scratch repository and its inputs ---------------------------------------------------------

@dataclass
class Scratch:
    root: Path                     # <tmp>/work/main: the cwd of every command
    env: dict
    cache: dict = field(default_factory=dict)

    def run(self, command: str, expect_status: int = 0, expect_text: str | None = None, env: dict | None = None) -> str:
        result = subprocess.run(["bash", "-c", command], cwd=self.root, env={**self.env, **(env or {})},
                                capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S)
        output = result.stdout + result.stderr
        assert result.returncode == expect_status, (
            f"{command!r} exited {result.returncode}, expected {expect_status}:\n{output[-4000:]}")
        if expect_text is not None:
            assert expect_text in output, f"{command!r}: {expect_text!r} not in its output:\n{output[-4000:]}"
        return output


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    base = tmp_path_factory.mktemp("docs")
    root = base / "work" / "main"
    root.mkdir(parents=True)
    skip = {".git", "runs", "build", ".pytest_cache", "configs", "benchmarks"}
    for entry in REPO.iterdir():
        if entry.name in skip or entry.name.endswith(".egg-info"):
            continue
        (root / entry.name).symlink_to(entry)
    shutil.copytree(REPO / "configs", root / "configs")
    shutil.copytree(REPO / "benchmarks", root / "benchmarks")
    if SHARED_DATASET.is_dir():
        target = base / "work" / "shared" / "datasets" / SHARED_DATASET.name
        shutil.copytree(SHARED_DATASET, target)
        read_only(target)
    home = base / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in {"DISPLAY", "WAYLAND_DISPLAY", "RAY_ADDRESS", "MONONAV_DISABLE_PLUGINS", "PYTEST_ADDOPTS"}}
    env.update(HOME=str(home), MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}")
    yield Scratch(root, env)
    for path in base.rglob("*"):  # let pytest clean up the read-only copy
        if path.is_dir() and not path.is_symlink():
            path.chmod(0o755)


def read_only(folder: Path):
    for path in sorted(folder.rglob("*"), reverse=True):
        path.chmod(0o555 if path.is_dir() else 0o444)
    folder.chmod(0o555)


def dataset(s: Scratch) -> str:
    path = s.root.parent / "shared" / "datasets" / SHARED_DATASET.name
    if not path.is_dir():
        pytest.skip(f"needs the demo dataset {SHARED_DATASET} (../shared/datasets/mononav-demo-hallway), absent here")
    return str(path)


def a_run(s: Scratch) -> str:
    """A finished default-config run folder (a short flight, made once per module)."""
    if "run" not in s.cache:
        out = s.run("mononav run configs/default.yaml --set run.max_time_s=8")
        folders = re.findall(r"^outputs: (\S+)$", out, flags=re.M)
        assert folders, out
        s.cache["run"] = str((s.root / folders[-1]).resolve())
    return s.cache["run"]


def chessboard_images(s: Scratch) -> str:
    if "images" not in s.cache:
        import cv2

        from test_calibrate import RADTAN, board_poses, render_board

        folder = s.root / "runs" / "board"
        folder.mkdir(parents=True, exist_ok=True)
        for i, T in enumerate(board_poses(6)):
            cv2.imwrite(str(folder / f"board{i}.png"), render_board(RADTAN, T))
        s.cache["images"] = "runs/board/*.png"
    return s.cache["images"]


def bench_episodes(s: Scratch):
    """An episodes.jsonl for ``mononav bench report runs/bench`` (the rows tests/test_bench_report.py uses)."""
    import json

    from test_bench_report import synthetic_rows

    folder = s.root / "runs" / "bench"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "episodes.jsonl").write_text("".join(json.dumps(row) + "\n" for row in synthetic_rows()))


def readme_example_output() -> list[str]:
    """The lines of the README's example of what ``mononav run`` prints."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"`mononav run` prints .*?\n```\n(.*?)\n```", text, flags=re.S)
    assert m, "README.md: the example of what `mononav run` prints is gone"
    return m.group(1).splitlines()


def check_default_run(output: str):
    """The quick start's run reaches the goal, and prints what the README's example shows: the same
    keys on the results line, then the same kinds of lines."""
    lines = [line for line in output.splitlines() if line.strip()]
    results = next((line for line in lines if line.startswith("outcome=")), None)
    assert results is not None, output
    assert results.startswith("outcome=goal_reached "), results
    example = readme_example_output()
    keys = lambda line: [item.split("=")[0] for item in line.split()]  # noqa: E731
    assert keys(example[0]) == keys(results), f"README example {example[0]!r} vs printed {results!r}"
    kinds = lambda ls: [line.split(":")[0] for line in ls if not line.startswith("outcome=")]  # noqa: E731
    assert kinds(example) == kinds(lines[lines.index(results):]), (example, lines)


# Checks of a command's output beyond its exit status (keyed like EXPECT).
CHECK = {
    "mononav run configs/default.yaml": check_default_run,
    "mononav plugins --kind planners": lambda out: re.search(r"planners\s+creep\s+mononav-hover\s+0\.1\.0", out) or
    pytest.fail(f"the example planner creep is not listed:\n{out}"),
}

def hover_installed(s: Scratch) -> dict:
    """docs/plugins.md's example distribution mononav-hover, "installed" from the doc's own blocks:
    its module and a dist-info with its entry points on PYTHONPATH (what ``pip install -e`` gives
    the entry-point lookup). Returns the environment that has it."""
    import tomllib

    if "hover" not in s.cache:
        text = (REPO / "docs" / "plugins.md").read_text(encoding="utf-8")
        blocks = {}
        for name, tag in (("pyproject.toml", "toml"), ("mononav_hover.py", "python")):
            m = re.search(rf"`mononav-hover/{re.escape(name)}`:\s*```{tag}\n(.*?)\n```", text, flags=re.S)
            assert m, f"docs/plugins.md: the {name} of the mononav-hover example is gone"
            blocks[name] = m.group(1)
        project = tomllib.loads(blocks["pyproject.toml"])["project"]
        site = s.root.parent.parent / "hover-site"
        info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
        info.mkdir(parents=True)
        (site / "mononav_hover.py").write_text(blocks["mononav_hover.py"] + "\n")
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
        (info / "entry_points.txt").write_text("".join(
            f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in points.items())
            for group, points in project["entry-points"].items()))
        s.cache["hover"] = str(site)
    return {"PYTHONPATH": os.pathsep.join(filter(None, [s.cache["hover"], s.env.get("PYTHONPATH")]))}


# Run before a command (keyed like EXPECT): what the docs assume exists already; may return
# environment variables for the command.
SETUP = {
    "mononav bench report runs/bench": bench_episodes,
    "mononav plugins --kind planners": hover_installed,
    "mononav run configs/default.yaml --set 'planner={type: creep, speed_m_s: 0.3}'": hover_installed,
}

FILLERS = {"{run}": a_run, "{dataset}": dataset, "{images}": chessboard_images}


def fill(command: str, s: Scratch) -> str:
    for placeholder, make in FILLERS.items():
        if placeholder in command:
            command = command.replace(placeholder, make(s))
    return command


# -- the tests -------------------------------------------------------------------------------------

def test_the_docs_show_commands():
    """The extraction finds the README's quick start and commands in several docs."""
    assert "mononav run configs/default.yaml" in DOCUMENTED
    assert "python -m pytest -n 2" in DOCUMENTED or any(c.startswith("python -m pytest") for c in DOCUMENTED)
    files = {w.split(":")[0] for doc in DOCUMENTED.values() for w in doc.where}
    assert "README.md" in files and len(files) >= 3, files


def test_every_table_key_is_a_documented_command():
    keys = set(NOT_RUN) | set(CONCRETE) | set(DEPENDS) | set(DEPENDS.values())
    stale = [k for k in sorted(keys) if k not in DOCUMENTED]
    assert not stale, ("these table keys match no command in README.md or docs/*.md any more; "
                       f"update tests/test_docs_commands.py to the changed command: {stale}")
    expected = {c for command in DOCUMENTED for c in concrete(command)}
    extra = (set(EXPECT) | set(SETUP) | set(CHECK)) - expected
    assert not extra, extra


def test_no_command_hides_in_an_untagged_block():
    """A fenced block without a language that shows ``mononav``/``python`` command lines must be tagged
    ``bash`` so this test runs it (output listings and YAML are fine untagged)."""
    hidden = []
    for path in DOC_FILES:
        for tag, body in fenced_blocks(path):
            if tag:
                continue
            for number, line in body:
                if re.match(r"^ {0,3}(\S+=\S+ )*(mononav|python|pip) ", line):
                    hidden.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not hidden, "tag these blocks ```bash:\n" + "\n".join(hidden)


def test_comment_stripping_and_continuations(tmp_path):
    assert strip_comment("mononav run a.yaml   # fly") == "mononav run a.yaml"
    assert strip_comment("mononav run a.yaml --set 'x=# not a comment'") == "mononav run a.yaml --set 'x=# not a comment'"
    assert strip_comment("echo a#b") == "echo a#b"
    doc = tmp_path / "d.md"
    doc.write_text("```bash\n# only a comment\nmononav a \\\n  --b   # c\n```\n```console\n$ mononav x\noutput\n```\n"
                   "```\nmononav hidden\n```\n")
    assert list(commands_in(doc)) == [(3, "mononav a --b"), (7, "mononav x")]


@pytest.mark.parametrize("command", list(params()))
def test_documented_command_runs(command, scratch):
    if command in NOT_RUN:
        pytest.skip(f"not run: {NOT_RUN[command]}")
    run_documented(command, scratch)


def run_documented(command: str, s: Scratch):
    """Run ``command``'s concrete lines once per module (a later command may depend on it)."""
    key = ("done", command)
    if key in s.cache:
        return
    if command in DEPENDS:
        run_documented(DEPENDS[command], s)
    for line in concrete(command):
        status, text = EXPECT.get(line, (0, None))
        env = SETUP[line](s) if line in SETUP else None
        if "shared/datasets/" + SHARED_DATASET.name in line:
            dataset(s)  # skips when this checkout has no ../shared
        output = s.run(fill(line, s), status, text, env)
        if line in CHECK:
            CHECK[line](output)
    s.cache[key] = True
