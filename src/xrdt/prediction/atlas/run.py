"""The run artifact of ATLAS: what a run folder holds, its checksum manifest, loading.

A run folder holds everything a planner needs to use the model:

    RUN/config.json                 TrainConfig (with the ATLASConfig) as JSON
    RUN/model.safetensors           best weights (lowest validation ADE)
    RUN/scene_autoencoder.safetensors   the scene autoencoder (when the C stream is used)
    RUN/normaliser.json             normalisation statistics of the training split
    RUN/residuals.json              Σ_h(t) (T_pred, 2, 2) m², measured on the validation split
    RUN/residuals_closed_loop.json  Σ_h(t) measured while HA-MPPI drives with this model
                                    (`xrdt sigma`; optional, written after training); the
                                    planner's default when present
    RUN/metrics.csv, metrics.json   per-epoch log; loss.png the loss curves
    RUN/checkpoint.pt               last epoch's full state (`--resume` continues from it)
    RUN/manifest.json               SHA-256 of the artifact files and the data kind/folder,
                                    written last; loading checks it (below)

Σ_h(t) is the second moment E[e_t e_tᵀ] of the position error at horizon step t (the mean error
is kept in it, which only makes the chance constraint more conservative), in the frame its file
names (`frame_of`): the *walking* frame of each prediction (x from the last observed position
towards the last predicted one; what `xrdt train` and `xrdt sigma` write) or, in runs written
before it, the last observed pose's *heading* frame (the Kalman filter's frame is the walking
one). For people who walk the two agree (within 6 mm in closed loop: heads point where people
walk); they differ for a prediction that walks on where the person stopped, whose error lies
along its own path (README, "Σ_h(t) in closed loop"). The loss is the paper's: the mean over
the horizon of the squared error ‖ĥ_t − h_t‖² of (x, y, θ) in m and rad (`loss="normalised"`
uses the normalised features).

`manifest.json` holds the SHA-256 and size of every artifact file and the kind and folder of the
data the run was trained on. Loading checks that every file the run's config needs is there and
matches it, so a truncated or swapped file is a clear error instead of a model that silently
predicts worse (a run without its scene autoencoder evaluates at more than twice its error) or
a raw safetensors traceback.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file

from xrdt.data.windows import Normaliser
from xrdt.prediction.atlas.config import TrainConfig
from xrdt.prediction.atlas.model import ATLAS, SceneAutoencoder

MANIFEST = "manifest.json"
# Files whose presence and contents define the model; logs and checkpoints are not checked.
CORE_FILES = ("config.json", "model.safetensors", "normaliser.json", "residuals.json")
SCENE_FILE = "scene_autoencoder.safetensors"
CLOSED_LOOP_FILE = "residuals_closed_loop.json"
# The frames a Σ_h(t) file may be written in, as its "frame" entry says.
FRAMES = {
    "walking": "walking frame of each prediction (x from the last observed position towards the "
    "last predicted one, or the heading when the prediction stands still; y left), m²",
    "heading": "last observed pose heading frame (x forward, y left), m²",
}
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
    payload: dict[str, Any] = {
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


def read_run_manifest(run: Path) -> dict[str, Any] | None:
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
    manifest = read_run_manifest(run)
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


def frame_of(payload: dict[str, Any]) -> str:
    """ "walking" or "heading": the frame of a Σ_h(t) file's payload (heading in older runs)."""
    return "walking" if str(payload.get("frame", "")).startswith("walking") else "heading"


def existing_run(out: Path) -> list[str]:
    """Run files already in OUT (empty when OUT is new or holds none)."""
    return [n for n in RUN_MARKERS if (out / n).exists()] if out.is_dir() else []


@dataclass
class Run:
    """A loaded run artifact."""

    config: TrainConfig
    model: ATLAS
    autoencoder: SceneAutoencoder | None
    normaliser: Normaliser
    sigma_h: np.ndarray  # (T_pred, 2, 2) m², on the validation split, in `sigma_frame`
    data: dict[str, Any] = field(default_factory=dict)  # kind and folder it was trained on
    sigma_closed_loop: np.ndarray | None = None  # the same, measured in closed loop
    closed_loop_info: dict[str, Any] = field(default_factory=dict)  # how it was measured
    sigma_frame: str = "heading"  # "walking" or "heading" (`frame_of`)

    def sigma(self, which: str = "auto") -> np.ndarray:
        """Σ_h(t): "offline" (the validation split), "closed-loop" (`xrdt sigma`) or "auto"
        (closed loop when measured, else offline)."""
        if which not in ("auto", "offline", "closed-loop"):
            raise ValueError(f"sigma must be auto, offline or closed-loop, got {which!r}")
        if which == "offline" or (which == "auto" and self.sigma_closed_loop is None):
            return self.sigma_h
        if self.sigma_closed_loop is None:
            raise FileNotFoundError(
                f"this run has no {CLOSED_LOOP_FILE}: measure it with `xrdt sigma --run RUN`"
            )
        return self.sigma_closed_loop

    def frame(self, which: str = "auto") -> str:
        """The frame ("walking" or "heading") of `sigma(which)`."""
        if self.sigma(which) is self.sigma_h:
            return self.sigma_frame
        return frame_of(self.closed_loop_info)


def load_run(run: str | Path, device: str = "cpu") -> Run:
    """Load RUN (see the module docstring). Raises FileNotFoundError naming a missing file and
    ValueError naming a damaged one (checked against RUN/manifest.json)."""
    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"ATLAS run folder not found: {run}")
    if not (run / "config.json").is_file():
        raise FileNotFoundError(f"{run} is not a complete ATLAS run: config.json is missing")
    try:
        cfg = TrainConfig.model_validate_json((run / "config.json").read_text())
    except ValueError as exc:
        raise ValueError(f"{run}/config.json is not a valid training config: {exc}") from exc
    manifest = verify_run(run, cfg.model.use_scene)
    model = ATLAS(cfg.model)
    model.load_state_dict(_load_weights(run / "model.safetensors"))
    model.to(device).eval()
    ae = None
    if cfg.model.use_scene:
        a = cfg.autoencoder
        ae = SceneAutoencoder(a.classes, a.height, a.width, cfg.model.scene_features)
        ae.load_state_dict(_load_weights(run / "scene_autoencoder.safetensors"))
        ae.eval()
    try:
        norm = Normaliser.from_json(json.loads((run / "normaliser.json").read_text()))
        offline = json.loads((run / "residuals.json").read_text())
        sigma = np.asarray(offline["sigma_h"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{run}: normaliser.json or residuals.json is damaged ({exc})") from exc
    closed, info = read_closed_loop_sigma(run, sigma.shape)
    data = (manifest or {}).get("data", {})
    return Run(cfg, model, ae, norm, sigma, data, closed, info, frame_of(offline))


def read_closed_loop_sigma(
    run: Path, shape: tuple[int, ...]
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """RUN/residuals_closed_loop.json's Σ_h(t) and the rest of the file (None, {} without it);
    ValueError when it is damaged, of another shape than the offline one, or not a covariance."""
    path = run / CLOSED_LOOP_FILE
    if not path.exists():
        return None, {}
    try:
        payload = json.loads(path.read_text())
        sigma = np.asarray(payload["sigma_h"], dtype=np.float64)
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is damaged ({exc})") from exc
    if sigma.shape != tuple(shape):
        raise ValueError(f"{path}: Σ_h has shape {sigma.shape}, the run's is {tuple(shape)}")
    eig = np.linalg.eigvalsh(0.5 * (sigma + np.swapaxes(sigma, 1, 2)))
    if not np.isfinite(sigma).all() or eig.min() < -1e-9:
        raise ValueError(f"{path}: Σ_h is not a finite positive semi-definite covariance")
    return sigma, {k: v for k, v in payload.items() if k != "sigma_h"}


def _load_weights(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors raises its own SafetensorError (and OSError)
        raise ValueError(f"{path} is not a readable safetensors file ({exc})") from exc
