"""Where offline commands write, and what ``--overwrite`` may remove (issue 26 item 3, issue 24 N4).

Inputs are read-only to every command: ``reconstruct`` and ``replay`` write into a new folder
under ``output.dir`` (default ``runs/``) or ``--output``, and refuse an ``--output`` that is, or
lies inside, the dataset or run they read. ``--overwrite`` removes only what the same command
wrote there before, decided by a small manifest (``.mononav-outputs.json``) the command writes
first, or for older folders by the command's own report file (``reconstruct.json`` /
``replay.json``); a folder that is not recognisably ours is refused, so a user's notes, a
``config.yaml`` or a ``recording/`` of their own is never deleted.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence

from .atomic import write_text_atomic
from .errors import InputError

__all__ = ["MANIFEST", "run_folder_name", "is_inside", "refuse_inside_inputs", "default_output_folder", "safe_component",
           "write_manifest", "owned_by", "clear_previous_outputs", "clear_previous_run", "RUN_MAP_FILE", "remove_own_outputs", "error_line"]

MANIFEST = ".mononav-outputs.json"
_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]+")


def safe_component(text: str, limit: int = 80) -> str:
    """``text`` as one safe path component: letters, digits and ``._+=-`` only (runs of anything
    else become ``_``), no leading dot or dash, at most ``limit`` characters; ``run`` when
    nothing is left."""
    out = _UNSAFE.sub("_", str(text)).strip("._-")
    out = out[:limit].rstrip("._-")
    return out or "run"


NAME_LIMIT = 80  # characters of a run folder's "what ran" part (the time stamp comes before it)


def _shown_value(value: object) -> str:
    """An override's value, short: a section swap by its type, lists joined, numbers as given."""
    if isinstance(value, dict):
        if "type" in value:
            rest = [k for k in value if k != "type"]
            return str(value["type"]) + ("+" + "+".join(f"{k}={_shown_value(value[k])}" for k in rest) if rest else "")
        return "+".join(f"{k}={_shown_value(v)}" for k, v in value.items()) or "{}"
    if isinstance(value, (list, tuple)):
        return ",".join(_shown_value(v) for v in value) or "[]"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def run_folder_name(source: Optional[str], overrides: Iterable[str] = (), name: Optional[str] = None) -> str:
    """What ran, as one safe path component: ``name`` when given (``--name``), else the config's
    stem followed by each ``--set`` override as ``key=value`` but ``output.*`` (a section swap shows its type:
    ``default+depth=multiview+planner.min_clearance_m=0.3``). Too long, the keys shorten to their
    last part, then the text is cut and ends in a hash of all overrides, so two different runs
    never read the same."""
    import hashlib

    import yaml

    if name is not None and str(name).strip():
        return safe_component(name, NAME_LIMIT)
    stem = Path(source).stem if source and not str(source).startswith("<") else "run"
    full, short = [], []
    items = [str(o) for o in overrides or ()]
    for item in items:
        key, _, text = item.partition("=")
        key = key.strip()
        if key == "output" or key.startswith("output."):
            continue  # where and how it was written, not what flew
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        shown = _shown_value(value)
        full.append(f"{key}={shown}")
        short.append(f"{key.rsplit('.', 1)[-1]}={shown}")
    for parts in (full, short):
        text = safe_component("+".join([stem, *parts]), 10 * NAME_LIMIT)
        if len(text) <= NAME_LIMIT:
            return text
    digest = hashlib.sha1("\n".join(items).encode("utf-8")).hexdigest()[:6]
    return safe_component(text[: NAME_LIMIT - 7], NAME_LIMIT - 7) + "-" + digest


def is_inside(path: str | os.PathLike[str], folder: str | os.PathLike[str]) -> bool:
    """``path`` is ``folder`` or lies inside it (both resolved; symlinks followed)."""
    try:
        p, f = Path(path).resolve(), Path(folder).resolve()
    except OSError:
        return False
    return p == f or f in p.parents


def refuse_inside_inputs(output: str | os.PathLike[str], inputs: Iterable[Any], what: str = "--output") -> None:
    """One line when ``output`` is (or lies inside) one of the ``inputs``: inputs are read-only."""
    for source in inputs:
        if source is not None and is_inside(output, source):
            raise InputError(f"{output}: {what} lies inside the input {source}, which is read-only; "
                             f"choose an output folder outside it (default: runs/)")


def default_output_folder(parent: str | os.PathLike[str], command: str, name: str, inputs: Iterable[Any] = ()) -> Path:
    """A new, empty ``parent/<time>-<command>-<name>[-N]`` (claimed with an atomic mkdir). A
    ``parent`` inside an input falls back to ``./runs``; one line when that is inside too."""
    from .recorder import unique_run_folder

    inputs = [i for i in inputs if i is not None]
    parent = Path(parent)
    if any(is_inside(parent, i) for i in inputs):
        parent = Path.cwd() / "runs"
    refuse_inside_inputs(parent, inputs, "the default output folder")
    if parent.exists() and not parent.is_dir():
        raise InputError(f"{parent}: output.dir is a file, expected a folder; choose the output with --output")
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return unique_run_folder(parent / f"{stamp}-{command}-{safe_component(name, 60)}")


def write_manifest(folder: str | os.PathLike[str], command: str) -> Path:
    """Mark ``folder`` as holding ``command``'s outputs (what ``--overwrite`` checks)."""
    from . import __version__

    path = Path(folder) / MANIFEST
    write_text_atomic(path, json.dumps({"command": command, "mononav": __version__}) + "\n")
    return path


def _json_object(path: Path) -> Optional[dict[str, Any]]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def owned_by(folder: str | os.PathLike[str], command: str, report: Optional[str] = None) -> bool:
    """``folder`` holds outputs of ``command``: its manifest says so, or (folders written before
    the manifest existed) its ``report`` file is a JSON object."""
    folder = Path(folder)
    manifest = _json_object(folder / MANIFEST)
    if manifest is not None:
        return manifest.get("command") == command
    return report is not None and _json_object(folder / report) is not None


def clear_previous_outputs(folder: str | os.PathLike[str], command: str, names: Sequence[str], report: Optional[str] = None) -> list[str]:
    """Remove the earlier outputs of ``command`` in ``folder``: only the names in ``names``, and
    only when the folder is ours (:func:`owned_by`); anything else stays. One line when the
    folder holds some of ``names`` but is not ours. Returns the removed names."""
    folder = Path(folder)
    present = [n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    if not present:
        return []
    if not owned_by(folder, command, report):
        raise InputError(f"{folder}: holds {', '.join(present)} but is not an output folder of mononav {command} "
                         f"(no {MANIFEST}); --overwrite removes only a previous {command}'s outputs: choose another --output")
    _remove_all(folder, present, f"the previous {command}'s output")
    return present


# A run's map file and its exports: map, map.bt, map_occupied.ply, map_mesh.ply (never maps.txt, mapping/).
RUN_MAP_FILE = re.compile(r"^map(_[a-z0-9]+)?(\.[a-z0-9]+)?$")


def is_previous_run(folder: str | os.PathLike[str]) -> bool:
    """``folder`` holds a MonoNav run: its summary.json (written from a run's first moment,
    outcome ``running``) is a JSON object with an ``outcome``."""
    summary = _json_object(Path(folder) / "summary.json")
    return summary is not None and "outcome" in summary


def clear_previous_run(folder: str | os.PathLike[str], names: Sequence[str], map_file: re.Pattern[str] = RUN_MAP_FILE) -> list[str]:
    """``--overwrite`` of a run folder (issue 24 N4): remove the previous run's artefacts, the
    known ``names`` and the map files, only when the folder holds a run (:func:`is_previous_run`);
    a user's notes, ``maps.txt`` or anything else stay. One line when the folder holds some of
    those names but no run. Returns the removed names."""
    folder = Path(folder)
    present = [n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    present += sorted(p.name for p in folder.iterdir() if map_file.match(p.name) and p.name not in present)
    if not present:
        return []
    if not is_previous_run(folder):
        raise InputError(f"{folder}: holds {', '.join(present)} but no run (no summary.json of a MonoNav run); "
                         "--overwrite replaces only a previous run's files: choose another --output")
    _remove_all(folder, present, "the previous run's file")
    return present


def _remove_all(folder: Path, names: Sequence[str], what: str) -> None:
    """Remove each of ``names`` in ``folder`` (a folder whole, a link itself, never its target);
    the first that cannot be removed is one line naming it and ``what`` it was."""
    for n in names:
        target = folder / n
        try:
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            else:
                target.unlink()
        except OSError as exc:
            raise InputError(f"{target}: cannot remove {what} ({exc.strerror or exc})") from None


def remove_own_outputs(folder: str | os.PathLike[str], names: Sequence[str], created: bool) -> None:
    """After a failed command: remove what it wrote (``names`` and the manifest) and, when the
    command created ``folder``, the folder itself if nothing else is left in it."""
    folder = Path(folder)
    for n in (*names, MANIFEST):
        target = folder / n
        try:
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            elif target.exists() or target.is_symlink():
                target.unlink()
        except OSError:
            pass
    # temporaries of atomic writes (".name.PID.tmp.ext") of this process
    try:
        for leftover in folder.glob(f".*.{os.getpid()}.tmp*"):
            leftover.unlink()
    except OSError:
        pass
    if created:
        try:
            folder.rmdir()
        except OSError:
            pass


def error_line(path: str | os.PathLike[str], exc: OSError, what: str = "write") -> str:
    """``PATH: cannot write (No space left on device)``: one line for a failed write."""
    return f"{path}: cannot {what} ({exc.strerror or type(exc).__name__})"
