"""Integrity of an ATLAS run folder: which files a run needs, and a checksum manifest.

`RUN/manifest.json` is written last when a run is saved: the SHA-256 and size of every artifact
file, and the kind and folder of the data it was trained on. Loading checks that every file the
run's config needs is there and matches the manifest, so a truncated or swapped file is a clear
error instead of a model that silently predicts worse (a run without its scene autoencoder
evaluates at more than twice its error) or a raw safetensors traceback.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"
# Files whose presence and contents define the model; logs and checkpoints are not checked.
CORE_FILES = ("config.json", "model.safetensors", "normaliser.json", "residuals.json")
SCENE_FILE = "scene_autoencoder.safetensors"
# Written by `xrdt train`: the presence of any of them means OUT already holds a run.
RUN_MARKERS = (*CORE_FILES, SCENE_FILE, "checkpoint.pt", MANIFEST)


def required_files(use_scene: bool) -> tuple[str, ...]:
    """The artifact files a run with this configuration needs."""
    return (*CORE_FILES, SCENE_FILE) if use_scene else CORE_FILES


def sha256(path: Path, block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def write_manifest(run: Path, use_scene: bool, data: dict[str, Any]) -> Path:
    """Checksums of the run's files and its data's kind/folder, as RUN/manifest.json."""
    files = {
        name: {"sha256": sha256(run / name), "bytes": (run / name).stat().st_size}
        for name in required_files(use_scene)
    }
    payload = {
        "format": 1,
        "files": files,
        "data": {
            **{k: data[k] for k in ("data", "scene") if k in data},
            **({"folder": str(Path(data["folder"]).resolve())} if "folder" in data else {}),
        },
    }
    path = run / MANIFEST
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    tmp.replace(path)
    return path


def read_manifest(run: Path) -> dict[str, Any] | None:
    """The manifest, or None for a run saved before manifests existed (with a warning)."""
    path = run / MANIFEST
    if not path.exists():
        warnings.warn(
            f"{run} has no {MANIFEST} (saved by an older xrdt): its files cannot be checked",
            stacklevel=3,
        )
        return None
    try:
        payload = json.loads(path.read_text())
        files = payload["files"]
        if not isinstance(files, dict):
            raise TypeError("files is not a table")
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is damaged ({exc}); the run cannot be checked") from exc
    return payload


def verify_run(run: Path, use_scene: bool) -> dict[str, Any] | None:
    """Raise FileNotFoundError / ValueError naming the first missing or damaged file; return
    the manifest (None for a run without one)."""
    for name in required_files(use_scene):
        if not (run / name).is_file():
            raise FileNotFoundError(f"{run} is not a complete ATLAS run: {name} is missing")
    manifest = read_manifest(run)
    if manifest is None:
        return None
    for name in required_files(use_scene):
        want = manifest["files"].get(name)
        if want is None:
            raise ValueError(f"{run}/{MANIFEST} does not list {name}, which the config needs")
        size = (run / name).stat().st_size
        if size != want.get("bytes"):
            raise ValueError(
                f"{run}/{name} is damaged: {size} bytes, the manifest says {want.get('bytes')} "
                "(truncated or replaced after saving)"
            )
        if sha256(run / name) != want.get("sha256"):
            raise ValueError(f"{run}/{name} is damaged: its SHA-256 differs from the manifest")
    return manifest


def existing_run(out: Path) -> list[str]:
    """Run files already in OUT (empty when OUT is new or holds none)."""
    return [n for n in RUN_MARKERS if (out / n).exists()] if out.is_dir() else []
