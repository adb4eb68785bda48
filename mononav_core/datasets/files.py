"""Reading a dataset's small files safely: the checks live in :mod:`mononav_core.input_files`
(calibration files use them too, outside this package); the names stay importable from here."""

from __future__ import annotations

from ..input_files import (MAX_DEPTH_BYTES, MAX_IMAGE_BYTES, MAX_JSON_BYTES, MAX_LIST_BYTES, MAX_POSE_FILE_BYTES, MiB,
                           file_problem, read_regular_bytes, read_regular_text)

__all__ = ["MiB", "MAX_IMAGE_BYTES", "MAX_LIST_BYTES", "MAX_POSE_FILE_BYTES", "MAX_JSON_BYTES", "MAX_DEPTH_BYTES",
           "file_problem", "read_regular_bytes", "read_regular_text"]
