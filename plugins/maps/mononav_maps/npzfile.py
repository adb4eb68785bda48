"""Writing and reading map files: numpy's ``.npz`` layout (a zip of ``.npy`` members, read by ``np.load``),
deflated at a fast level.

``np.savez_compressed`` deflates at zlib's default level, which took 8-16 s for the ~150 MB of
a 28 s simulated flight's TSDF (measured on the shared 2-core machine); level 1 takes ~2.7 s for
a file ~13% larger.

The file appears under its name only once complete (written to a temporary name, then renamed):
a full disk or a signal mid-save leaves the previous file or none, never a corrupt one.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from mononav_core.atomic import write_with_atomic

# What a damaged or foreign file raises somewhere between opening and reading its last member.
_READ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error)


def save_npz(path: Path, arrays: dict, compresslevel: int = 1) -> Path:
    """Write ``arrays`` (name -> array) to ``path`` exactly as given (no ``.npz`` appended)."""

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
            for name, array in arrays.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)

    return write_with_atomic(Path(path), write)


def load_npz(path: Path, what: str) -> dict:
    """Every member of an ``.npz`` map file, read now (name -> array), or one ValueError naming
    the file: a truncated or foreign file fails here, not halfway through building the map."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        arrays["format"]  # noqa: B018 - every map file names its format
    except _READ_ERRORS as exc:
        raise ValueError(f"{path}: not {what} file ({type(exc).__name__}: {exc})") from None
    return arrays
