"""A cache of exported depth networks (ONNX / OpenVINO IR), one folder per exported model.

An entry is named by what it is an export *of* (checkpoint, family, input size, backend,
precision) and holds a ``manifest.json`` saying what it was built *from* (a fingerprint of the
weights, and the torch / transformers / backend versions). An entry whose manifest disagrees is
stale, one that cannot be read is corrupt: both are rebuilt, with a one-line notice in the log.
Entries are built in a temporary folder and renamed into place, so a crash mid-export never
leaves a half-written entry that looks valid.

Exports run in a child process (``run_in_child``: ``python -m mononav_depth.export_cache``)
under an address-space limit (RLIMIT_AS, ``export_memory_limit_mb``), so an export's peak
(ZoeD_N's ONNX export peaked at 18.5 GB resident in-process) neither stays in the flying
process nor takes the machine down: past the limit the child fails with one line and the
parent is untouched. The child's measured peak (resident and virtual) goes into the manifest.
Weights are identified by the sha256 of their files (``file_fingerprint``, memoised by size and
modification time), so a warm start never loads the torch model to decide the cache is valid.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable, Mapping, Optional, TypeVar

from mononav_core.errors import InputError

log = logging.getLogger("mononav_core.depth.export")

T = TypeVar("T")
MANIFEST = "manifest.json"
HASH_MEMO = ".file-hashes.json"
MEMORY_LIMIT_ENV = "MONONAV_EXPORT_MEMORY_MB"


def default_cache_dir() -> Path:
    """``$MONONAV_CACHE_DIR/depth-export``, else ``$XDG_CACHE_HOME/mononav/depth-export`` (~/.cache)."""
    root = os.environ.get("MONONAV_CACHE_DIR")
    if root:
        return Path(root).expanduser() / "depth-export"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg).expanduser() / "mononav" / "depth-export"


def digest(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()


def weights_fingerprint(model) -> str:
    """Cheap identity of a torch model's weights: config, and per tensor its shape, sum and a few values.

    Hashing every byte of a 1.3 GB checkpoint on each start would cost seconds; a changed
    checkpoint changes these figures (a fine-tune moves every tensor's sum)."""
    import torch

    h = hashlib.sha256(model.config.to_json_string(use_diff=False).encode())
    with torch.no_grad():
        for name, t in model.state_dict().items():
            flat = t.detach().reshape(-1)
            head = flat[:8].to(torch.float64).tolist() if flat.numel() else []
            total = float(flat.to(torch.float64).sum()) if flat.is_floating_point() else int(flat.sum())
            h.update(f"{name}:{tuple(t.shape)}:{t.dtype}:{total!r}:{head!r};".encode())
    return h.hexdigest()


def file_fingerprint(paths: Iterable[Path], memo_dir: Optional[Path] = None) -> str:
    """sha256 over the bytes of ``paths`` (names and contents, in the order given).

    Each file's sha256 is memoised in ``memo_dir/.file-hashes.json`` under its absolute path,
    size, mtime and inode, so a warm start of a 1.4 GB checkpoint costs a stat, not a re-read.
    """
    memo_path = Path(memo_dir) / HASH_MEMO if memo_dir is not None else None
    memo: dict = {}
    if memo_path is not None:
        try:
            memo = json.loads(memo_path.read_text())
        except (OSError, ValueError):
            memo = {}
    changed = False
    h = hashlib.sha256()
    for path in paths:
        path = Path(path).resolve()
        st = path.stat()
        key = f"{path}|{st.st_size}|{st.st_mtime_ns}|{st.st_ino}"
        one = memo.get(key)
        if one is None:
            fh = hashlib.sha256()
            with open(path, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 22), b""):
                    fh.update(chunk)
            one = memo[key] = fh.hexdigest()
            changed = True
        h.update(f"{path.name}:{one};".encode())
    if changed and memo_path is not None:
        try:
            memo_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = memo_path.with_name(f"{HASH_MEMO}.{os.getpid()}")
            tmp.write_text(json.dumps(memo, indent=0, sort_keys=True))
            os.replace(tmp, memo_path)
        except OSError:  # a read-only cache still works, it just re-hashes next time
            pass
    return h.hexdigest()


def default_memory_limit_mb() -> int:
    """The child's address-space limit: ``$MONONAV_EXPORT_MEMORY_MB``, else 80 % of physical memory.

    RLIMIT_AS bounds *virtual* memory, which runs ~1 GB above resident for torch + the runtimes
    (measured: 0.96 GB virtual, 0.27 GB resident right after importing torch, onnxruntime and
    openvino), so the limit is on the generous side of what the export really holds."""
    env = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise InputError(f"${MEMORY_LIMIT_ENV}: expected a whole number of MB, got {env!r}") from None
        if value < 0:
            raise InputError(f"${MEMORY_LIMIT_ENV}: expected >= 0 MB (0: no limit), got {value}")
        return value
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 0
    return int(total * 0.8) >> 20


def run_in_child(target: str, kwargs: Mapping[str, object], memory_limit_mb: int, what: str) -> dict:
    """Call ``target`` ("module:function") with ``kwargs`` (JSON-able) in a fresh Python process
    whose address space is limited to ``memory_limit_mb`` (0: unlimited). Returns the function's
    result dict plus ``peak_rss_mb``, ``peak_vm_mb``, ``seconds`` and ``memory_limit_mb``.
    A failure is one InputError line naming ``what``, the child's last error line and, when the
    limit was hit, the setting that raises it."""
    with tempfile.TemporaryDirectory(prefix="mononav-export-child-") as tmp:
        spec_path, result_path = Path(tmp) / "spec.json", Path(tmp) / "result.json"
        spec_path.write_text(json.dumps({"target": target, "kwargs": dict(kwargs), "memory_limit_mb": int(memory_limit_mb),
                                         "result": str(result_path)}))
        env = dict(os.environ)
        # the child imports what this process imports (editable installs, pytest's pythonpath)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "mononav_depth.export_cache", str(spec_path)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        if proc.returncode == 0 and result_path.is_file():
            result = json.loads(result_path.read_text())
            result["wall_seconds"] = round(time.perf_counter() - t0, 2)
            return result
        err = [line for line in proc.stderr.strip().splitlines() if line.strip()]
        last = err[-1].strip()[:200] if err else f"exit status {proc.returncode}"
        out_of_memory = any(k in proc.stderr for k in ("MemoryError", "bad_alloc", "failed to map segment", "Cannot allocate memory", "can't allocate memory",
                                                       "out of memory", "std::length_error"))
        if out_of_memory or proc.returncode in (-9, 137):
            raise InputError(
                f"{what}: the export ran out of its memory bound ({memory_limit_mb} MB address space; {last}); "
                f"raise it with ${MEMORY_LIMIT_ENV} (0: no limit) or free memory"
            )
        raise InputError(f"{what}: the export failed in its child process ({last})")


def _child_main(spec_path: str) -> None:
    import importlib
    import resource

    spec = json.loads(Path(spec_path).read_text())
    limit = int(spec["memory_limit_mb"]) << 20
    if limit:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    t0 = time.perf_counter()
    module, _, func = spec["target"].partition(":")
    result = getattr(importlib.import_module(module), func)(**spec["kwargs"]) or {}
    status = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
    result.update(
        seconds=round(time.perf_counter() - t0, 2),
        # ru_maxrss is in kB on Linux; VmPeak is the address-space peak the limit applies to
        peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        peak_vm_mb=round(int(status.get("VmPeak", "0 kB").split()[0]) / 1024, 1),
        memory_limit_mb=int(spec["memory_limit_mb"]),
    )
    Path(spec["result"]).write_text(json.dumps(result))


def cached_build(
    cache_dir: Path,
    name_fields: Mapping[str, object],
    built_from: Mapping[str, object],
    filename: str,
    build: Callable[[Path], Optional[dict]],
    load: Callable[[Path], T],
    label: str,
) -> tuple[T, Path, bool]:
    """Load ``filename`` from its cache entry, (re)building it first when missing, stale or corrupt.

    Returns (loaded, path to the file, whether it was built now). ``build(folder)`` writes
    ``folder/filename`` (and any side files) and may return a dict of how the build went (the
    child's peak memory, seconds), kept in the manifest as ``export``; ``load(path)`` opens it
    and raises if unreadable.
    """
    entry = Path(cache_dir) / f"{label}-{digest(dict(name_fields))[:16]}"
    wanted = {"name": {k: str(v) for k, v in name_fields.items()}, "built_from": {k: str(v) for k, v in built_from.items()}}
    problem = _check_entry(entry, filename, wanted)
    if problem is None:
        try:
            return load(entry / filename), entry / filename, False
        except Exception as exc:  # a truncated or foreign file: whatever the runtime raises
            problem = f"corrupt ({type(exc).__name__}: {_first_line(exc)})"
    if problem != "missing":
        log.warning("depth export cache %s is %s; rebuilding it", entry, problem)
    _build_entry(entry, filename, wanted, build)
    return load(entry / filename), entry / filename, True


def _check_entry(entry: Path, filename: str, wanted: dict) -> Optional[str]:
    if not entry.exists():
        return "missing"
    try:
        manifest = json.loads((entry / MANIFEST).read_text())
    except (OSError, ValueError) as exc:
        return f"corrupt (manifest unreadable: {type(exc).__name__})"
    if not (entry / filename).is_file():
        return f"corrupt ({filename} missing)"
    if manifest.get("name") != wanted["name"]:
        return "corrupt (manifest names another export)"
    old = manifest.get("built_from") or {}
    changed = [k for k in wanted["built_from"] if old.get(k) != wanted["built_from"][k]]
    if changed:
        return f"stale ({', '.join(changed)} changed)"
    return None


def _build_entry(entry: Path, filename: str, wanted: dict, build: Callable[[Path], None]) -> None:
    entry.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{entry.name}-", dir=entry.parent))
    try:
        info = build(staging)
        if not (staging / filename).is_file():
            raise RuntimeError(f"export wrote no {filename}")
        manifest = dict(wanted, export=info) if info else wanted
        (staging / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True, default=str))
        if info:
            log.info("depth export %s built in %.1f s (child peak %s MB resident, %s MB virtual)", entry.name,
                     float(info.get("seconds", 0.0)), info.get("peak_rss_mb"), info.get("peak_vm_mb"))
        if entry.exists():
            shutil.rmtree(entry, ignore_errors=True)
        try:
            os.rename(staging, entry)
        except OSError:  # another process published the same entry first: use theirs
            shutil.rmtree(staging, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:160] if text else type(exc).__name__


if __name__ == "__main__":  # the export child: python -m mononav_depth.export_cache SPEC.json
    _child_main(sys.argv[1])
