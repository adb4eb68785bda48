"""Single key presses from a terminal, without root and without an X display.

The original used pynput, which needs an X server (or root for uinput). A terminal is enough:
the tty is put in cbreak mode (keys arrive one by one, no echo; Ctrl-C still raises
KeyboardInterrupt) and read without blocking in a thread; the previous mode is restored on
close and at interpreter exit. Keys come from stdin, or from another terminal given by its
device path (e.g. a second ssh session's /dev/pts/N).
"""

from __future__ import annotations

import atexit
import os
import select
import sys
import threading
from typing import Callable, Optional


def terminal_available(device_path: Optional[str] = None) -> bool:
    """True when keys can be read: ``device_path`` is a tty, or stdin is one."""
    if device_path is not None:
        try:
            fd = os.open(device_path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            return False
        try:
            return os.isatty(fd)
        finally:
            os.close(fd)
    try:
        return sys.stdin is not None and os.isatty(sys.stdin.fileno())
    except (AttributeError, OSError, ValueError):
        return False


class KeyReader:
    """Calls ``on_key(char)`` (lower case) for every key pressed, from a background thread."""

    def __init__(self, on_key: Callable[[str], None], device_path: Optional[str] = None, poll_s: float = 0.02):
        self._on_key = on_key
        self._device_path = device_path
        self._poll_s = poll_s
        self._fd: Optional[int] = None
        self._owns_fd = False
        self._saved_mode = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.error: Optional[str] = None

    def start(self) -> None:
        import termios
        import tty

        if self._device_path is not None:
            self._fd = os.open(self._device_path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
            self._owns_fd = True
        else:
            self._fd = sys.stdin.fileno()
        if not os.isatty(self._fd):
            self._release_fd()
            raise OSError(f"{self._device_path or 'stdin'} is not a terminal")
        self._saved_mode = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd, termios.TCSANOW)
        atexit.register(self._restore_mode)
        self._thread = threading.Thread(target=self._run, name="CrazyflieKeys", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._fd], [], [], self._poll_s)
                if not ready:
                    continue
                data = os.read(self._fd, 64)
            except BlockingIOError:
                continue
            except OSError as exc:  # the terminal went away
                self.error = str(exc)
                return
            if not data:
                self._stop.wait(self._poll_s)
                continue
            for char in data.decode("utf-8", errors="ignore"):
                self._on_key(char.lower())

    def _restore_mode(self) -> None:
        if self._fd is not None and self._saved_mode is not None:
            import termios

            try:
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved_mode)
            except (OSError, termios.error):
                pass
            self._saved_mode = None

    def _release_fd(self) -> None:
        if self._owns_fd and self._fd is not None:
            os.close(self._fd)
        self._fd = None
        self._owns_fd = False

    def close(self) -> None:
        """Stop reading and restore the terminal. Safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        self._restore_mode()
        atexit.unregister(self._restore_mode)
        self._release_fd()
