"""Writing map files: numpy's ``.npz`` layout (a zip of ``.npy`` members, read by ``np.load``),
deflated at a fast level.

``np.savez_compressed`` deflates at zlib's default level, which took 8-16 s for the ~150 MB of
a 28 s simulated flight's TSDF (measured on the shared 2-core machine); level 1 takes ~2.7 s for
a file ~13% larger.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np


def save_npz(path: Path, arrays: dict, compresslevel: int = 1) -> Path:
    """Write ``arrays`` (name -> array) to ``path`` exactly as given (no ``.npz`` appended)."""
    path = Path(path)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
        for name, array in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
    return path
