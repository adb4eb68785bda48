"""A cache of exported depth networks (ONNX / OpenVINO IR), one folder per exported model.

An entry is named by what it is an export *of* (checkpoint, family, input size, backend,
precision) and holds a ``manifest.json`` saying what it was built *from* (a fingerprint of the
weights, and the torch / transformers / backend versions). An entry whose manifest disagrees is
stale, one that cannot be read is corrupt: both are rebuilt, with a one-line notice in the log.
Entries are built in a temporary folder and renamed into place, so a crash mid-export never
leaves a half-written entry that looks valid.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Mapping, Optional, TypeVar

log = logging.getLogger("mononav_core.depth.export")

T = TypeVar("T")
MANIFEST = "manifest.json"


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


def cached_build(
    cache_dir: Path,
    name_fields: Mapping[str, object],
    built_from: Mapping[str, object],
    filename: str,
    build: Callable[[Path], None],
    load: Callable[[Path], T],
    label: str,
) -> tuple[T, Path, bool]:
    """Load ``filename`` from its cache entry, (re)building it first when missing, stale or corrupt.

    Returns (loaded, path to the file, whether it was built now). ``build(folder)`` writes
    ``folder/filename`` (and any side files); ``load(path)`` opens it and raises if unreadable.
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
        build(staging)
        if not (staging / filename).is_file():
            raise RuntimeError(f"export wrote no {filename}")
        (staging / MANIFEST).write_text(json.dumps(wanted, indent=1, sort_keys=True))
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
