"""Import Open3D on machines without a system libusb.

Open3D's shared library links ``libusb-1.0.so.0``. When the system has none, we load the
copy shipped by the ``libusb-package`` wheel (a cflib dependency) with RTLD_GLOBAL first, so
the dynamic loader resolves Open3D's dependency by soname. Every module that needs Open3D
imports it through :func:`import_open3d`.
"""

from __future__ import annotations

import ctypes
import importlib
from typing import Any

__all__ = ["import_open3d"]

_LOADED = None


def _preload_libusb() -> None:
    try:
        ctypes.CDLL("libusb-1.0.so.0", mode=ctypes.RTLD_GLOBAL)
        return
    except OSError:
        pass
    try:
        import libusb_package
    except ImportError:
        return  # let the Open3D import fail with its own message
    path = libusb_package.get_library_path()
    if path is not None:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)


def import_open3d() -> Any:
    """Return the ``open3d`` module, preloading libusb when the system lacks it."""
    global _LOADED
    if _LOADED is None:
        _preload_libusb()
        try:
            _LOADED = importlib.import_module("open3d")
        except ImportError as exc:
            # Ctrl-C / SIGTERM inside Open3D's own imports surfaces as an ImportError: it is the
            # interrupt, not a broken install, so the caller must see the interrupt.
            cause = exc.__context__
            while cause is not None and not isinstance(cause, KeyboardInterrupt):
                cause = cause.__context__
            if cause is not None:
                raise cause from None
            raise
    return _LOADED
