"""Where an offline command (``reconstruct``, ``replay``) writes: its output folder made ready
(never inside an input, earlier outputs replaced only with ``--overwrite``), the names of what it
writes, and the one line of a failed write (a full disk: :class:`OutputWriteError`, exit 1).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence, Union

from ..errors import InputError, MonoNavError

if TYPE_CHECKING:
    from ..config import RunConfig

# The folders a command reads (never written into).
Inputs = Sequence[Union[str, os.PathLike[str]]]

# What reconstruct writes into its output folder (an earlier run's are never merged with new
# ones; --overwrite removes exactly these, and only in a folder reconstruct wrote).
OUTPUT_NAMES = ("reconstruct.json", "top_down.png", "config.yaml", "kinect-rgb-images", "kinect-depth-images",
                "kinect-intrinsics.json", "crazyflie-rgb-images", "crazyflie-poses", "intrinsics.json",
                "crazyflie-timestamps.txt")


# The map backend's file and its exports: map, map.bt, map_occupied.ply, map_mesh.ply ... (not maps.txt)
MAP_OUTPUT = r"^map(_[a-z0-9]+)?(\.[a-z0-9]+)?$"


def check_writable(folder: Path, what: str = "--output") -> None:
    """Refuse folders without write permission bits, even for root (who bypasses them): a
    dataset shipped read-only (like shared/datasets) must stay untouched."""
    probe = Path(folder)
    while not probe.exists():
        probe = probe.parent
    if not (probe.stat().st_mode & 0o222) or not os.access(probe, os.W_OK):
        raise InputError(f"{folder}: cannot write there (read-only); choose another folder with {what}")


def output_names(folder: Path, names: Sequence[str] = OUTPUT_NAMES, pattern: Optional[str] = None) -> list[str]:
    """The outputs of a command present in ``folder``: ``names``, plus entries matching ``pattern``."""
    import re

    folder = Path(folder)
    found = [n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    if pattern is not None and folder.is_dir():
        found += sorted(p.name for p in folder.iterdir() if re.match(pattern, p.name) and p.name not in found)
    return found


def prepare_output(folder: Path, overwrite: bool = False, names: Sequence[str] = OUTPUT_NAMES,
                   what: str = "--output", command: str = "reconstruct", pattern: Optional[str] = MAP_OUTPUT,
                   inputs: Inputs = ()) -> None:
    """Make ``folder`` ready for a command's outputs, in one line when it cannot be: inside an
    input (inputs are read-only), a file in the way, no write permission, or an earlier run's
    outputs there (refused unless ``overwrite``, which removes them first so stale frames never
    mix with new ones: only ``names`` / ``pattern`` entries, and only in a folder the same
    command wrote, see :mod:`mononav_core.output_folders`). Writes the folder's manifest."""
    from ..output_folders import clear_previous_outputs, refuse_inside_inputs, write_manifest

    folder = Path(folder)
    refuse_inside_inputs(folder, inputs, what)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: {what} is a file, expected a folder")
    check_writable(folder, what)
    stale = output_names(folder, names, pattern) if folder.is_dir() else []
    if stale and not overwrite:
        raise InputError(f"{folder}: already holds outputs of an earlier run ({', '.join(stale)}); "
                         f"pass --overwrite to replace them or choose another {what}")
    if stale:
        clear_previous_outputs(folder, command, stale, report=f"{command}.json")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_manifest(folder, command)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create the {what} folder ({exc.strerror or exc})") from None


class OutputWriteError(MonoNavError):
    """An output file could not be written (disk full, quota, I/O error): one line, exit 1."""

    exit_code = 1


def _write_error_line(output: Path, exc: OSError) -> str:
    name = exc.filename if exc.filename else output
    why = exc.strerror
    if not why:  # an OSError made from a message (a video encoder's broken pipe): the disk may say why
        try:
            st = os.statvfs(output)
            why = "No space left on device" if st.f_bavail * st.f_frsize < 1024 * 1024 else None
        except OSError:
            pass
    return f"{name}: cannot write the output ({why or type(exc).__name__}); nothing was kept in {output}"


def default_output(config: RunConfig, command: str, source: str | os.PathLike[str], inputs: Inputs) -> Path:
    """A new folder ``output.dir/<time>-<command>-<source name>`` for a command's outputs
    (``runs/`` by default); never inside one of ``inputs`` (then ``./runs``; one line when that
    is inside an input too)."""
    from ..output_folders import default_output_folder

    name = Path(source).resolve().name.split(".")[0] or "dataset"
    return default_output_folder(config.output.dir, command, name, inputs)


def check_dataset_folder(dataset: Path, what: str = "dataset") -> None:
    """One line when the recording folder is missing or cannot be read."""
    from ..datasets.rosbag import is_rosbag

    if is_rosbag(dataset):
        return  # a bag file (or rosbag2 folder): the reader says what is wrong with it
    if not dataset.exists():
        raise InputError(f"{dataset}: {what} folder not found")
    if not dataset.is_dir():
        raise InputError(f"{dataset}: {what} is a file, expected a recording folder")
    try:
        next(iter(os.scandir(dataset)), None)
    except OSError as exc:
        raise InputError(f"{dataset}: cannot read the {what} folder ({exc.strerror or exc})") from None
