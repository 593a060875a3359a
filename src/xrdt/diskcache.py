"""An on-disk cache of arrays that are expensive to measure and cheap to store (the Kalman
predictor's Σ_h(t) from simulated walks: 10-30 s per scenario, which every pool worker and
every test process otherwise measures again).

Entries are keyed on the arguments *and* on a hash of the whole `xrdt` package's source, so any
change to the code that produced an entry makes a new one. Hand-written rather than
`joblib.Memory` because that keys on the cached function's own source only (a change to the
crowd model would not invalidate Σ_h) and lets parallel workers compute the same entry at once;
here a per-entry file lock makes the second worker wait for the first one's result.

Location: `$XRDT_CACHE_DIR`, else `$XDG_CACHE_HOME/xrdt`, else `~/.cache/xrdt`.
`XRDT_CACHE_DIR=off` turns the cache off. An unreadable or damaged entry is measured again; a
cache folder that cannot be written is skipped (the value is still returned).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

PACKAGE = Path(__file__).resolve().parent


def cache_dir() -> Path | None:
    """The cache folder, or None when `XRDT_CACHE_DIR=off`."""
    env = os.environ.get("XRDT_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("off", "0", "") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "xrdt"


@lru_cache(maxsize=1)
def source_hash() -> str:
    """sha256 over every source and data file of the installed `xrdt` package, and numpy's
    version (its float kernels produced the entry)."""
    h = hashlib.sha256(np.__version__.encode())
    for path in sorted(PACKAGE.rglob("*")):
        if path.suffix in (".py", ".yaml") and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(PACKAGE)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def entry_key(kind: str, args: dict[str, Any]) -> str:
    """The file stem of an entry: `kind` and a hash of the JSON-serialisable `args` and the
    package source."""
    blob = json.dumps({"kind": kind, "args": args, "source": source_hash()}, sort_keys=True)
    return f"{kind}-{hashlib.sha256(blob.encode()).hexdigest()[:32]}"


def cached_array(
    kind: str,
    args: dict[str, Any],
    compute: Callable[[], np.ndarray],
    valid: Callable[[np.ndarray], bool] = lambda a: True,
) -> np.ndarray:
    """`compute()`, or the stored result of an earlier call with the same kind, args and source.
    `valid` rejects a stored array (wrong shape, not finite), which is then measured again."""
    folder = cache_dir()
    if folder is None:
        return compute()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = open(folder / f"{entry_key(kind, args)}.lock", "a+")  # noqa: SIM115
    except OSError:
        return compute()
    path = folder / f"{entry_key(kind, args)}.npy"
    with lock:
        # A second worker waits here for the first's result; on a file system without locks
        # (some network mounts) both measure it.
        with contextlib.suppress(OSError):
            fcntl.flock(lock, fcntl.LOCK_EX)
        stored = _load(path)
        if stored is not None and valid(stored):
            return stored
        value = compute()
        _store(path, value)
        return value


def _load(path: Path) -> np.ndarray | None:
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None


def _store(path: Path, value: np.ndarray) -> None:
    # Written beside the entry and renamed over it: a reader never sees half a file.
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            np.save(f, np.asarray(value), allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
