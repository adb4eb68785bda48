"""Recorded data: the MonoNav dataset layout (read and write) and TUM RGB-D (read).

Import the submodules directly (``from mononav_core.datasets.mononav import read_mononav``);
``read_recording`` picks the layout of a folder.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["detect_format", "read_recording"]


def detect_format(folder) -> str:
    """'mononav' or 'tum' from the folder's contents; InputError when neither."""
    from .mononav import is_mononav_folder
    from .tum import is_tum_folder

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: dataset folder not found")
    if is_mononav_folder(folder):
        return "mononav"
    if is_tum_folder(folder):
        return "tum"
    raise InputError(
        f"{folder}: not a recognised dataset (expected a MonoNav folder with crazyflie-rgb-images/ "
        "or a TUM RGB-D folder with rgb.txt)"
    )


def read_recording(folder, format: str = "auto", lenient: bool = False, **kwargs):
    """Read a recording of either layout (``format``: mononav | tum | auto)."""
    if format == "auto":
        format = detect_format(folder)
    if format == "mononav":
        from .mononav import read_mononav

        return read_mononav(folder, lenient=lenient, **kwargs)
    if format == "tum":
        from .tum import read_tum

        return read_tum(folder, lenient=lenient, **kwargs)
    raise ValueError(f"unknown dataset format {format!r}; expected mononav, tum or auto")
