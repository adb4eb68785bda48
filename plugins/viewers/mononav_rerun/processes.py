"""The viewer's child processes (Rerun's own CLI) and the ports they listen on.

A child is started in a process group of its own and ended with that whole group: ``rerun`` on
PATH is often a wrapper (a pyenv shim, a pip console script, ``python -m rerun``) that starts the
real binary as *its* child, so ending only the process we started would leave the binary (and
the port it holds) behind.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional, Sequence


def rerun_command() -> list[str]:
    """How to start Rerun's CLI: ``rerun`` on PATH (as ``rerun.spawn`` looks it up), else the
    installed rerun-sdk's own (``python -m rerun``)."""
    exe = shutil.which("rerun")
    return [exe] if exe else [sys.executable, "-m", "rerun"]


def start(cmd: Sequence[str], env: Optional[dict] = None, stderr=None) -> subprocess.Popen:
    """``cmd`` in a new session (its own process group), no stdin, stdout discarded."""
    return subprocess.Popen(list(cmd), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=stderr if stderr is not None else subprocess.DEVNULL,
                            start_new_session=os.name != "nt")


def _group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid`` (Linux: from /proc)."""
    proc = Path("/proc")
    if not proc.is_dir():
        try:
            os.killpg(pgid, 0)
            return [pgid]
        except (ProcessLookupError, PermissionError):
            return []
    members = []
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()  # after "pid (comm) ": state ppid pgrp ...
        if len(fields) > 2 and fields[0] != "Z" and int(fields[2]) == pgid:
            members.append(int(entry.name))
    return members


def stop(proc: Optional[subprocess.Popen], timeout_s: float = 5.0) -> None:
    """End ``proc`` and every process of its group: SIGTERM, then SIGKILL after ``timeout_s``."""
    if proc is None:
        return
    if os.name == "nt":
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
        return
    pgid = proc.pid  # start_new_session: the child leads its own group

    def send(sig) -> None:
        try:
            os.killpg(pgid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    send(signal.SIGTERM)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        proc.poll()  # reap our own child so that it does not count as alive
        if not _group_members(pgid):
            break
        time.sleep(0.05)
    else:
        send(signal.SIGKILL)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        pass


def port_open(host: str, port: int, timeout_s: float = 1.0) -> bool:
    """Whether something accepts TCP connections at ``host:port``."""
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            return True
    except (OSError, ValueError):
        return False


def wait_for_port(host: str, port: int, timeout_s: float, proc: Optional[subprocess.Popen] = None) -> bool:
    """Wait until ``host:port`` accepts connections; False at the timeout or as soon as ``proc``
    (the process that should listen there) has exited."""
    end = time.monotonic() + timeout_s
    while True:
        if port_open(host, port, timeout_s=0.5):
            return True
        if (proc is not None and proc.poll() is not None) or time.monotonic() > end:
            return False
        time.sleep(0.1)


def port_free(host: str, port: int) -> bool:
    """Whether a server could bind ``host:port`` now."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, int(port)))
            return True
        except OSError:
            return False


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return s.getsockname()[1]
