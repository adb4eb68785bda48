"""Recorded data: the MonoNav dataset layout (read and write), TUM RGB-D and ROS bags (read).

Import the submodules directly (``from mononav_core.datasets.mononav import read_mononav``);
``read_recording`` picks the layout of a folder (or bag file).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError

if TYPE_CHECKING:
    from .recording import Recording

__all__ = ["detect_format", "read_recording"]


def detect_format(folder: str | os.PathLike[str]) -> str:
    """'mononav', 'tum' or 'rosbag' from the folder's contents (or the bag file); InputError when none."""
    from .mononav import is_mononav_folder
    from .rosbag import is_rosbag
    from .tum import is_tum_folder

    folder = Path(folder)
    if is_rosbag(folder):
        return "rosbag"
    if not folder.is_dir():
        raise InputError(f"{folder}: dataset folder not found")
    if is_mononav_folder(folder):
        return "mononav"
    if is_tum_folder(folder):
        return "tum"
    raise InputError(
        f"{folder}: not a recognised dataset (expected a MonoNav folder with crazyflie-rgb-images/, "
        "a TUM RGB-D folder with rgb.txt, or a ROS bag: a rosbag2 folder with metadata.yaml, .bag, .mcap or .db3)"
    )


def read_recording(folder: str | os.PathLike[str], format: str = "auto", lenient: bool = False,
                   **kwargs: Any) -> Recording:
    """Read a recording of any layout (``format``: mononav | tum | rosbag | auto). ``pose_track=False``
    reads independent views (training data): poses are checked one by one, not as a flown track."""
    if format == "auto":
        format = detect_format(folder)
    if format == "mononav":
        from .mononav import read_mononav

        return read_mononav(folder, lenient=lenient, **kwargs)
    if format == "tum":
        from .tum import read_tum

        return read_tum(folder, lenient=lenient, **kwargs)
    if format == "rosbag":
        from .rosbag import read_rosbag

        return read_rosbag(folder, lenient=lenient, **kwargs)
    raise ValueError(f"unknown dataset format {format!r}; expected mononav, tum, rosbag or auto")
