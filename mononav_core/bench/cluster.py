"""Where a suite's episodes fly: this process, a local Ray instance, or a Ray cluster.

Which one (issue 26 item 8, issue 24 N32):
- ``--workers 0``: this process, no Ray.
- ``--workers N``: a local Ray instance with N CPUs; a ``RAY_ADDRESS`` in the environment is
  ignored, and the command says so.
- neither: the cluster ``RAY_ADDRESS`` names when it is set (as ``ray job submit`` sets it),
  else a local instance with every core. A local instance is always a new one (``address="local"``):
  a cluster someone started on this machine is never joined unasked.
- ``--address HOST:PORT``: that cluster. ``--address auto``: the cluster ``RAY_ADDRESS`` names, or
  else the last one ``ray start`` made on this machine, joined with a warning that names it;
  refused when there is none (another program's ``ray.init`` instance is never joined, unlike
  Ray's own ``auto``) or when another user started it (the owner of the file ``ray start`` wrote).

Joining is bounded in time: the address must answer a TCP connection within
``CONNECT_PROBE_S``, and Ray's own connection within ``connect_timeout_s()`` (default 30 s,
``MONONAV_RAY_CONNECT_TIMEOUT_S``); Ray's retry messages are kept off the terminal meanwhile. Once
connected one line says the cluster's address, its alive nodes and CPUs.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import tempfile
import threading
from dataclasses import dataclass
from types import ModuleType
from typing import Callable, Iterator, Mapping, Optional, TypedDict

from ..errors import ConfigError, MonoNavError
from ..errors import first_line as one_line

RAY_ADDRESS_ENV = "RAY_ADDRESS"
CONNECT_TIMEOUT_ENV = "MONONAV_RAY_CONNECT_TIMEOUT_S"
CONNECT_TIMEOUT_S = 30.0
CONNECT_PROBE_S = 5.0
EXIT_NO_CLUSTER = 2


@dataclass(frozen=True)
class Target:
    """``kind``: process | local | cluster; ``address`` for a cluster; ``named_by`` says who chose
    it (--address, RAY_ADDRESS, auto); ``notes``: lines to print before flying."""

    kind: str
    address: Optional[str] = None
    named_by: str = ""
    workers: Optional[int] = None
    notes: tuple[str, ...] = ()
    flag: str = "--address"  # what named the address, for the error lines

    def describe(self) -> str:
        if self.kind == "process":
            return "this process"
        if self.kind == "local":
            return f"local Ray, {self.workers or 'all'} CPUs"
        return f"the Ray cluster at {self.address} ({self.named_by})"


def connect_timeout_s() -> float:
    text = os.environ.get(CONNECT_TIMEOUT_ENV)
    if not text:
        return CONNECT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (0 < value <= 3600):
        raise ConfigError(f"{CONNECT_TIMEOUT_ENV}={text!r}: expected seconds, more than 0 and at most 3600")
    return value


def _found_on_this_machine() -> tuple[Optional[str], list[str]]:
    """(the last ``ray start`` cluster's address or None, every Ray GCS address running here)."""
    try:
        from ray._private import services  # Ray's own discovery, as ``ray.init(address="auto")`` uses it

        latest = services.find_bootstrap_address(None)
        # Ray's private discovery is not annotated (unused-ignore: where Ray is absent it is untyped anyway).
        running = sorted(services.find_gcs_addresses())  # type: ignore[no-untyped-call, unused-ignore]
    except Exception:  # another Ray version: fall back to the file `ray start` writes
        latest, running = None, []
        with contextlib.suppress(OSError):
            with open(_cluster_file()) as f:
                latest = f.read().strip() or None
    return latest, running


def _cluster_file() -> str:
    """Where ``ray start`` writes the address of the cluster it started (Ray's own path:
    ``$RAY_TMPDIR/ray/ray_current_cluster``, under /tmp by default)."""
    try:
        from ray._common.utils import get_ray_address_file  # Ray 2.4x; older ones: the fallback below

        return str(get_ray_address_file(None))
    except Exception:  # another Ray version: where Ray 2 keeps it on Linux
        root = os.environ.get("RAY_TMPDIR") or os.environ.get("TMPDIR") or "/tmp"
        return os.path.join(root, "ray", "ray_current_cluster")


def _cluster_owner() -> Optional[int]:
    """The uid whose ``ray start`` wrote the cluster file (None when unknown). Not the latest
    session folder's owner: any program's ``ray.init`` makes a newer one."""
    with contextlib.suppress(OSError):
        return os.stat(_cluster_file()).st_uid
    return None


def resolve(workers: Optional[int], address: Optional[str], environ: Optional[Mapping[str, str]] = None) -> Target:
    """Where to fly, from the options and the environment (no connection yet)."""
    environ = os.environ if environ is None else environ
    env = (environ.get(RAY_ADDRESS_ENV) or "").strip()
    if address is not None:
        address = address.strip()
        if not address:
            raise ConfigError("--address '': expected auto, local or HOST:PORT of a running Ray cluster")
    if address is None or address == "local":
        note: tuple[str, ...] = ()
        if env and (workers is not None or address == "local"):
            why = ("--workers 0 flies in this process" if workers == 0 else
                   f"--workers {workers} starts a local Ray instance" if workers else "--address local starts a local Ray instance")
            note = (f"mononav: note: {RAY_ADDRESS_ENV}={env} ignored: {why}",)
        if workers == 0:
            return Target("process", notes=note)
        if env and workers is None and address is None:
            if env == "local":
                return Target("local")
            if env == "auto":
                return _auto(f"{RAY_ADDRESS_ENV}=auto")
            return Target("cluster", _check_address(env, RAY_ADDRESS_ENV), f"named by {RAY_ADDRESS_ENV}", flag=RAY_ADDRESS_ENV)
        return Target("local", workers=workers, notes=note)
    if address == "auto":
        if env and env not in ("auto", "local"):
            return Target("cluster", _check_address(env, RAY_ADDRESS_ENV), f"--address auto: named by {RAY_ADDRESS_ENV}",
                          flag=RAY_ADDRESS_ENV)
        return _auto("--address auto")
    return Target("cluster", _check_address(address, "--address"), "named by --address")


def _auto(flag: str) -> Target:
    found, running = _found_on_this_machine()
    if found is None:
        others = (f"; {len(running)} other Ray instance(s) run here ({', '.join(running)}), started by programs, "
                  "not joined unasked") if running else ""
        raise ConfigError(f"{flag}: no Ray cluster started on this machine with `ray start` and {RAY_ADDRESS_ENV} is "
                          f"unset{others}; name the cluster with --address HOST:PORT")
    owner = _cluster_owner()
    if owner is not None and hasattr(os, "getuid") and owner != os.getuid():
        raise ConfigError(f"{flag}: the Ray cluster found on this machine ({found}) belongs to another user "
                          f"(uid {owner}); name the cluster you mean with --address HOST:PORT")
    warning = (f"mononav: warning: {flag} joins the Ray cluster at {found}, found on this machine (the last "
               f"`ray start`), not one you named; name it with --address {found} (or {RAY_ADDRESS_ENV}) to silence this")
    return Target("cluster", _check_address(found, flag), "found by --address auto", notes=(warning,), flag=flag)


def _check_address(address: str, flag: str) -> str:
    split_address(address, flag)
    return address


def split_address(address: str, flag: str = "--address") -> tuple[str, int]:
    """HOST:PORT (also ``ray://HOST:PORT`` and ``[v6]:PORT``) -> (host, port)."""
    bare = address.split("://", 1)[1] if "://" in address else address
    host, colon, port = bare.rpartition(":")
    host = host.strip("[]")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"{flag} {address!r}: expected auto, local or HOST:PORT of a running Ray cluster "
                          "(e.g. 10.0.0.5:6379)")
    return host, int(port)


def probe(address: str, flag: str, timeout_s: float = CONNECT_PROBE_S) -> None:
    """Refuse at once an address where nothing listens (Ray itself retries for minutes)."""
    host, port = split_address(address, flag)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except socket.gaierror as exc:
        raise ConfigError(f"{flag} {address}: cannot resolve host {host!r} ({exc.strerror or exc})") from None
    except socket.timeout:
        raise ConfigError(f"{flag} {address}: no answer within {timeout_s:g} s; is the Ray cluster up and the port "
                          "reachable from here?") from None
    except OSError as exc:
        raise ConfigError(f"{flag} {address}: nothing answers there ({exc.strerror or exc}); is the Ray cluster up "
                          "(`ray start --head`)?") from None


@contextlib.contextmanager
def _stderr_kept_aside() -> Iterator[Callable[[], None]]:
    """Ray's native connection retries write to file descriptor 2: keep them in a temporary file
    while connecting (``lines()`` reads them), then give the terminal back."""
    sys.stderr.flush()
    saved = os.dup(2)
    spool = tempfile.TemporaryFile()
    os.dup2(spool.fileno(), 2)
    restored = threading.Event()

    def restore() -> None:
        if not restored.is_set():
            restored.set()
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
            os.dup2(saved, 2)

    try:
        yield restore
    finally:
        restore()
        os.close(saved)
        spool.close()


class _Quiet(TypedDict):
    """ray.init's keywords that keep Ray's logging off the terminal."""

    log_to_driver: bool
    configure_logging: bool
    logging_level: int


def init(target: Target) -> ModuleType:
    """``ray.init`` for the target; returns the ``ray`` module. A cluster that does not answer in
    time ends the command with one line (nothing has flown yet)."""
    # Ray's native failure handler (absl's, installed in the driver and in every Ray process)
    # prints a stack dump on SIGTERM before Ray's own handler exits 1: a bench ended by a signal
    # must land its episodes and exit 143 / 129 quietly (24 N20). Crashes (SIGSEGV) still end
    # the process; they lose only the native trace. Set before `import ray` (read there) and
    # inherited by the processes Ray starts; an explicit setting is kept.
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
    try:
        import ray
    except ImportError:
        raise ConfigError("mononav bench needs Ray: pip install 'mononav[bench]' (or --workers 0 to fly in this process)") from None
    quiet = _Quiet(log_to_driver=False, configure_logging=True, logging_level=logging.ERROR)  # what Ray made of "ERROR"
    if target.kind == "local":
        try:
            # Episodes pass small dicts: a small object store suits small machines and CI.
            # address="local": never join a cluster found on this machine (RAY_ADDRESS aside).
            ray.init(address="local", num_cpus=target.workers or os.cpu_count() or 1,
                     object_store_memory=100 * 1024**2, include_dashboard=False, **quiet)
        except Exception as exc:
            raise MonoNavError(f"cannot start a local Ray instance ({one_line(exc)}); --workers 0 flies without Ray") from None
        return ray
    flag = target.flag
    address = target.address
    assert address is not None  # a cluster target names its address (resolve)
    limit = connect_timeout_s()
    probe(address, flag, min(CONNECT_PROBE_S, limit))
    done = threading.Event()
    with _stderr_kept_aside() as restore:
        def give_up() -> None:
            if done.is_set():
                return
            restore()
            sys.stderr.write(f"mononav: error: {flag} {target.address}: no Ray cluster answered within {limit:g} s "
                             f"(a port that is not a Ray head's?); set {CONNECT_TIMEOUT_ENV} for a slower network\n")
            sys.stderr.flush()
            os._exit(EXIT_NO_CLUSTER)  # Ray's connection cannot be cancelled; nothing has flown yet

        timer = threading.Timer(limit, give_up)
        timer.daemon = True
        timer.start()
        try:
            ray.init(address=address, **quiet)
        except Exception as exc:
            raise ConfigError(f"{flag} {target.address}: cannot join the Ray cluster ({one_line(exc)})") from None
        finally:
            done.set()
            timer.cancel()
    return ray


def describe_connected(ray: ModuleType, target: Target) -> str:
    """One line: where the episodes fly, with the cluster's address, alive nodes and CPUs."""
    try:
        address = ray.get_runtime_context().gcs_address
    except Exception:
        address = target.address or "?"
    try:
        nodes = sum(1 for n in ray.nodes() if n.get("Alive", n.get("alive")))
    except Exception:
        nodes = None
    cpus = ray.cluster_resources().get("CPU", 0)
    where = "local Ray instance" if target.kind == "local" else f"Ray cluster ({target.named_by})"
    node_text = f"{nodes} node{'s' if nodes != 1 else ''}" if nodes is not None else "? nodes"
    return f"ray: {where} at {address}: {node_text}, {cpus:g} CPUs"
