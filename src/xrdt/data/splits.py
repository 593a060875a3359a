"""Session-level train/val/test splits (no session in two splits), deterministic from a seed."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def split_sessions(
    session_ids: Sequence[str],
    fractions: tuple[float, float, float] = (0.7, 0.15, 0.15),
    seed: int = 0,
) -> dict[str, list[str]]:
    """Assign whole sessions to train/val/test with the given fractions (rounded, each split gets
    at least one session when there are three or more)."""
    ids = sorted(set(session_ids))
    if len(ids) != len(session_ids):
        raise ValueError("session ids must be unique")
    if abs(sum(fractions) - 1.0) > 1e-9 or min(fractions) < 0:
        raise ValueError(f"fractions must be non-negative and sum to 1, got {fractions}")
    order = np.random.default_rng(seed).permutation(len(ids))
    n = len(ids)
    n_val = round(fractions[1] * n)
    n_test = round(fractions[2] * n)
    if n >= 3:
        n_val, n_test = max(1, n_val), max(1, n_test)
    n_train = n - n_val - n_test
    shuffled = [ids[i] for i in order]
    return {
        "train": sorted(shuffled[:n_train]),
        "val": sorted(shuffled[n_train : n_train + n_val]),
        "test": sorted(shuffled[n_train + n_val :]),
    }


def write_manifest(path: str | Path, splits: dict[str, list[str]], seed: int) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"seed": seed, **splits}, indent=2))
    return path


def read_manifest(path: str | Path) -> dict[str, list[str]]:
    data = json.loads(Path(path).read_text())
    missing = {"train", "val", "test"} - set(data)
    if missing:
        raise ValueError(f"split manifest {path} lacks {sorted(missing)}")
    return {k: list(data[k]) for k in ("train", "val", "test")}


def split_ids(splits: dict[str, list[str]], split: str, where: str = "the manifest") -> list[str]:
    """The session ids of one split of a manifest, or of all three ("all": e.g. a folder of test
    sessions on a floor plan no training saw); ValueError naming the split otherwise."""
    if split == "all":
        return [sid for k in ("train", "val", "test") for sid in splits.get(k, [])]
    if split not in splits:
        raise ValueError(f"{where}: no split {split!r} (train, val, test or all)")
    return list(splits[split])
