"""ATLAS inputs as tensors: from folders of MCAP sessions (all four streams) or from ETH/UCY
(ego-motion and neighbours only).

Two stages, one container each: `xrdt.data.windows.WindowSet` is the raw windowing output (numpy,
scene frames as indices; the data layer, which must not import the model), and `WindowTensors` is
the one model-ready container — normalised, scene codes in place — for training, evaluation and
a PyTorch `DataLoader` (it is a `Dataset`; `collate` stacks its items into an `ATLASBatch` and
targets). Fields: H (W, T_obs, 3), P (W, T_obs, M, F_p), P_mask (W, T_obs, M), C (W, T_obs, F_c),
C_mask (W, T_obs), G (W, T_obs, 2), G_mask (W, T_obs), R (W, T_obs, 4), R_mask (W, T_obs) (zeros
and False without a robot), target (W, T_pred, 3) — (x, y, θ) relative to the last observed pose,
in its heading frame.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from xrdt.data.features import targets, to_heading_frame, to_world
from xrdt.data.recording import read_session
from xrdt.data.splits import read_manifest
from xrdt.data.sync import synchronise, wrap
from xrdt.data.trajectories import Windows
from xrdt.data.windows import Normaliser, WindowSet, make_windows
from xrdt.prediction.atlas.config import AutoencoderConfig, TrainConfig
from xrdt.prediction.atlas.model import INPUTS, ROBOT_FEATURES, ATLASBatch, SceneAutoencoder


@dataclass
class WindowTensors(ATLASBatch, Dataset[tuple[ATLASBatch, Tensor]]):
    """The model inputs of a split (ATLASBatch's fields) and their normalised targets
    (W, T_pred, 3). Item k is (inputs of window k without the batch axis, its target)."""

    target: Tensor

    @classmethod
    def from_windows(
        cls, w: WindowSet, norm: Normaliser, codes: np.ndarray | None = None, code_size: int = 0
    ) -> WindowTensors:
        """Normalised tensors of raw windows; codes (F, code_size) are the scene codes of the
        frames that `w.C` indexes (None: no scene stream, C_mask all False)."""
        w = norm.normalise(w)
        f = torch.float32
        n, T = w.H.shape[:2]
        C_mask = w.C >= 0 if codes is not None else np.zeros_like(w.C, bool)
        C = np.zeros((n, T, code_size), np.float32)
        if codes is not None and C_mask.any():
            C[C_mask] = codes[w.C[C_mask]]
        R = np.zeros((n, T, ROBOT_FEATURES)) if w.R is None else w.R
        R_mask = np.zeros((n, T), bool) if w.R_mask is None else w.R_mask
        return cls(
            H=torch.as_tensor(w.H, dtype=f),
            P=torch.as_tensor(w.P.reshape(n, T, w.P.shape[2], -1), dtype=f),
            P_mask=torch.as_tensor(w.P_mask),
            C=torch.as_tensor(C),
            C_mask=torch.as_tensor(C_mask),
            G=torch.as_tensor(w.G, dtype=f),
            G_mask=torch.as_tensor(w.G_mask),
            R=torch.as_tensor(R, dtype=f),
            R_mask=torch.as_tensor(R_mask),
            target=torch.as_tensor(w.target, dtype=f),
        )

    def __getitem__(self, k: int) -> tuple[ATLASBatch, Tensor]:
        if not -len(self) <= k < len(self):
            raise IndexError(f"window {k} out of range (0..{len(self) - 1})")
        return ATLASBatch(*(getattr(self, f)[k] for f in INPUTS)), self.target[k]

    @staticmethod
    def collate(items: list[tuple[ATLASBatch, Tensor]]) -> tuple[ATLASBatch, Tensor]:
        """`DataLoader(windows, collate_fn=WindowTensors.collate)`: items → (ATLASBatch, targets
        (B, T_pred, 3))."""
        inputs = ATLASBatch(*(torch.stack([getattr(b, f) for b, _ in items]) for f in INPUTS))
        return inputs, torch.stack([t for _, t in items])

    def batch(
        self, idx: Tensor | slice, device: str | torch.device = "cpu"
    ) -> tuple[ATLASBatch, Tensor]:
        """The model inputs and the normalised targets (B, T_pred, 3) of windows `idx`."""
        b = ATLASBatch(*(getattr(self, k)[idx] for k in INPUTS)).to(device)
        return b, self.target[idx].to(device)

    def subset(self, n: int, seed: int = 0) -> WindowTensors:
        """At most n windows, drawn without replacement."""
        if n >= len(self):
            return self
        idx = torch.as_tensor(np.random.default_rng(seed).choice(len(self), n, replace=False))
        return WindowTensors(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @staticmethod
    def concat(parts: list[WindowTensors]) -> WindowTensors:
        return WindowTensors(
            **{
                f.name: torch.cat([getattr(p, f.name) for p in parts])
                for f in fields(WindowTensors)
            }
        )


@dataclass
class SessionData:
    """One session's windows and its segmentation frames (F, H, W) uint8 (C indexes them)."""

    session_id: str
    windows: WindowSet
    frames: np.ndarray


def load_sessions(
    folder: str | Path,
    session_ids: list[str],
    *,
    obs: int = 20,
    pred: int = 40,
    stride: int = 10,
    max_people: int = 8,
) -> list[SessionData]:
    """Read, synchronise and window the named sessions `<folder>/<id>.mcap`."""
    folder = Path(folder)
    out = []
    for sid in session_ids:
        path = folder / f"{sid}.mcap"
        if not path.exists():
            raise FileNotFoundError(f"session {sid} not found: {path}")
        s = read_session(path)
        ss = synchronise(s)
        w = make_windows(ss, obs, pred, stride, max_people)
        frames = [f.data for f in s.frames.get(ss.frame_topic, [])]
        arr = np.stack(frames) if frames else np.zeros((0, 1, 1), np.uint8)
        out.append(SessionData(sid, w, arr))
    return out


def fit_normaliser(sessions: list[SessionData]) -> Normaliser:
    ws = [s.windows for s in sessions if len(s.windows)]
    if not ws:
        raise ValueError("no training windows: sessions are shorter than T_obs + T_pred")

    def cat(name: str) -> np.ndarray | None:
        parts = [getattr(w, name) for w in ws]
        return None if any(p is None for p in parts) else np.concatenate(parts)

    merged: dict[str, Any] = {f.name: cat(f.name) for f in fields(ws[0])}
    return Normaliser.fit(WindowSet(**merged))


# ---------------------------------------------------------------------------------- ETH/UCY
def _headings(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Displacements (A, T, 2) (the first repeats the second) and headings (A, T) of observed
    tracks (A, T, 2); a standing agent keeps its previous heading."""
    d = np.diff(obs, axis=1)
    d = np.concatenate([d[:, :1], d], 1)
    heading = np.arctan2(d[..., 1], d[..., 0])
    still = np.linalg.norm(d, axis=-1) < 1e-3
    for k in range(1, obs.shape[1]):
        heading[:, k] = np.where(still[:, k], heading[:, k - 1], heading[:, k])
    return d, heading


def ethucy_windows(
    obs: np.ndarray, future: np.ndarray, neighbours: np.ndarray, max_people: int = 8
) -> WindowSet:
    """ETH/UCY windows as an ATLAS WindowSet with the social stream from the neighbours.

    obs (A, T_obs, 2), future (A, T_pred, 2) world positions; neighbours (A, M, T_obs, 2) relative
    positions (NaN-padded). The agent's heading is the direction of its last displacement (kept
    from before when it stands still). H: displacements (the first repeats the second) rotated into
    the frame of the last observed heading, and the heading change; P: per neighbour (relative
    position, relative velocity) in the same frame — the `max_people` nearest at the last frame —
    stored in P (A, T_obs, M, 2, 2) so it flattens to 4 features; no scene, no gaze.
    """
    A, T, _ = obs.shape
    d, heading = _headings(obs)
    th = heading[:, -1]

    def rot(v: np.ndarray) -> np.ndarray:  # (A, ..., 2) into each agent's last heading frame
        return to_heading_frame(v, th.reshape((A,) + (1,) * (v.ndim - 2)))

    dth = wrap(np.diff(heading, axis=1, prepend=heading[:, :1]))
    H = np.concatenate([rot(d), dth[..., None]], -1)
    fd = np.diff(np.concatenate([obs[:, -1:], future], 1), axis=1)
    fth = np.arctan2(fd[..., 1], fd[..., 0])
    fth = np.where(np.linalg.norm(fd, axis=-1) < 1e-3, th[:, None], fth)
    target = targets(future, fth, obs[:, -1], th)
    P = np.zeros((A, T, max_people, 2, 2))
    Pm = np.zeros((A, T, max_people), bool)
    if neighbours.size:
        last = np.linalg.norm(neighbours[:, :, -1], axis=-1)  # (A, M), NaN for padding
        order = np.argsort(np.where(np.isfinite(last), last, np.inf), axis=1)[:, :max_people]
        nb = np.take_along_axis(neighbours, order[:, :, None, None], 1)  # (A, m, T, 2)
        vel = np.diff(nb, axis=2, prepend=nb[:, :, :1])
        m = nb.shape[1]
        ok = np.isfinite(nb).all(-1).transpose(0, 2, 1)  # (A, T, m)
        P[:, :, :m, 0] = np.nan_to_num(rot(nb).transpose(0, 2, 1, 3))
        P[:, :, :m, 1] = np.nan_to_num(rot(vel).transpose(0, 2, 1, 3))
        Pm[:, :, :m] = ok
    return WindowSet(
        H=H,
        P=P,
        P_mask=Pm,
        C=np.full((A, T), -1, int),
        G=np.zeros((A, T, 2)),
        G_mask=np.zeros((A, T), bool),
        target=target,
        start=np.zeros(A, int),
    )


def ethucy_to_world(pred: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Predicted (A, T_pred, ≥2) positions in the agents' heading frames → world (A, T_pred, 2)."""
    return to_world(pred, obs[:, -1], _headings(obs)[1][:, -1])


@dataclass
class Prepared:
    """The three splits as tensors, their normaliser and the scene autoencoder (or None)."""

    train: WindowTensors
    val: WindowTensors
    test: WindowTensors
    normaliser: Normaliser
    autoencoder: SceneAutoencoder | None
    info: dict[str, Any]


def data_kind(folder: Path, cfg: TrainConfig) -> str:
    if cfg.data != "auto":
        return cfg.data
    if (folder / "splits.json").exists():
        return "sessions"
    if (folder / cfg.ethucy_scene).is_dir():
        return "ethucy"
    raise FileNotFoundError(
        f"{folder} is neither a session folder (no splits.json) nor an ETH/UCY tree "
        f"(no {cfg.ethucy_scene}/ folder)"
    )


def train_autoencoder(
    sessions: list[SessionData], cfg: AutoencoderConfig, code: int, seed: int
) -> tuple[SceneAutoencoder, list[float]]:
    """Fit the scene autoencoder (cross-entropy reconstruction) on frames of the training
    sessions; returns it and the per-epoch loss."""
    rng = np.random.default_rng(seed)
    picked = []
    for s in sessions:
        if len(s.frames):
            k = min(cfg.frames_per_session, len(s.frames))
            picked.append(s.frames[rng.choice(len(s.frames), k, replace=False)])
    torch.manual_seed(seed)
    ae = SceneAutoencoder(cfg.classes, cfg.height, cfg.width, code)
    if not picked:
        return ae, []
    frames = torch.as_tensor(np.concatenate(picked))
    opt = torch.optim.Adam(ae.parameters(), lr=cfg.lr)
    losses = []
    for _ in range(cfg.epochs):
        perm = torch.randperm(len(frames))
        total = 0.0
        for i in range(0, len(frames), cfg.batch_size):
            seg = frames[perm[i : i + cfg.batch_size]]
            target = ae.one_hot(seg).argmax(1)
            loss = torch.nn.functional.cross_entropy(ae(seg), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(seg)
        losses.append(total / len(frames))
    return ae.eval(), losses


@torch.no_grad()
def scene_codes(ae: SceneAutoencoder, frames: np.ndarray, batch: int = 512) -> np.ndarray:
    """(F, code) codes of (F, H, W) maps."""
    if len(frames) == 0:
        return np.zeros((0, ae.code), np.float32)
    out = [ae.encode(torch.as_tensor(frames[i : i + batch])) for i in range(0, len(frames), batch)]
    return torch.cat(out).numpy()


def split_tensors(
    sessions: list[SessionData],
    norm: Normaliser,
    autoencoder: SceneAutoencoder | None,
    code_size: int,
    name: str = "the split",
) -> WindowTensors:
    """The model-ready windows of a list of sessions (scene codes from `autoencoder`, or no
    scene stream without one); an error naming `name` when none has a complete window."""
    parts = [
        WindowTensors.from_windows(
            s.windows,
            norm,
            scene_codes(autoencoder, s.frames) if autoencoder is not None else None,
            code_size,
        )
        for s in sessions
        if len(s.windows)
    ]
    if not parts:
        raise ValueError(f"{name} has no complete window")
    return WindowTensors.concat(parts)


def prepare_sessions(
    folder: str | Path,
    cfg: TrainConfig,
    autoencoder: SceneAutoencoder | None = None,
    log: Callable[[str], None] = print,
) -> Prepared:
    """Windows of the session split in `folder/splits.json`; trains the scene autoencoder on the
    training sessions unless one is given (or the model does not use the C stream)."""
    folder = Path(folder)
    manifest = folder / "splits.json"
    if not manifest.exists():
        raise FileNotFoundError(f"{manifest} not found (write one with `xrdt synth`)")
    splits = read_manifest(manifest)
    m = cfg.model
    t0 = time.perf_counter()
    loaded = {
        k: load_sessions(
            folder,
            ids,
            obs=m.obs,
            pred=m.pred,
            stride=cfg.stride if k == "train" else cfg.eval_stride,
            max_people=cfg.max_people,
        )
        for k, ids in splits.items()
    }
    norm = fit_normaliser(loaded["train"])
    ae_losses: list[float] = []
    if autoencoder is None and m.use_scene:
        autoencoder, ae_losses = train_autoencoder(
            loaded["train"], cfg.autoencoder, m.scene_features, cfg.seed
        )
        log(f"scene autoencoder: loss {ae_losses[0]:.3f} → {ae_losses[-1]:.3f}")
    tensors = {
        k: split_tensors(sessions, norm, autoencoder, m.scene_features, f"the {k} split")
        for k, sessions in loaded.items()
    }
    info = {
        "data": "sessions",
        "folder": str(folder),
        "sessions": {k: len(v) for k, v in splits.items()},
        "windows": {k: len(v) for k, v in tensors.items()},
        # recorded time: the synchronised grid spans of the sessions
        "hours": {k: sum(len(s.frames) for s in v) * m.dt / 3600 for k, v in loaded.items()},
        "autoencoder_loss": ae_losses,
        "prepare_s": time.perf_counter() - t0,
    }
    return _subsample(
        Prepared(tensors["train"], tensors["val"], tensors["test"], norm, autoencoder, info), cfg
    )


def prepare_ethucy(root: str | Path, cfg: TrainConfig) -> Prepared:
    """The leave-one-scene-out split of `cfg.ethucy_scene` (train/val of the other scenes, test of
    that scene) with the neighbours as the social stream."""
    m = cfg.model
    if m.use_scene or m.use_gaze:
        raise ValueError("ETH/UCY has no video or gaze: use the H or H+P configuration")
    t0 = time.perf_counter()
    norm = Normaliser.fit(ethucy_split(root, cfg, "train")[1])
    tens: dict[str, WindowTensors] = {}
    for k in ("train", "val", "test"):
        t = ethucy_split(root, cfg, k, norm)[2]
        assert t is not None
        tens[k] = t
    info = {
        "data": "ethucy",
        "folder": str(root),
        "scene": cfg.ethucy_scene,
        "windows": {k: len(v) for k, v in tens.items()},
        "prepare_s": time.perf_counter() - t0,
    }
    return _subsample(Prepared(tens["train"], tens["val"], tens["test"], norm, None, info), cfg)


def _subsample(p: Prepared, cfg: TrainConfig) -> Prepared:
    if cfg.max_train_windows:
        p.train = p.train.subset(cfg.max_train_windows, cfg.seed)
    if cfg.max_eval_windows:
        p.val = p.val.subset(cfg.max_eval_windows, cfg.seed + 1)
        p.test = p.test.subset(cfg.max_eval_windows, cfg.seed + 2)
    p.info["windows_used"] = {"train": len(p.train), "val": len(p.val), "test": len(p.test)}
    return p


def prepare(folder: str | Path, cfg: TrainConfig, **kw: Any) -> Prepared:
    folder = Path(folder)
    kind = data_kind(folder, cfg)
    return prepare_ethucy(folder, cfg) if kind == "ethucy" else prepare_sessions(folder, cfg, **kw)


# ------------------------------------------------------------------------------ evaluation


def ethucy_split(
    root: str | Path | None, cfg: TrainConfig, split: str, norm: Normaliser | None = None
) -> tuple[Windows, WindowSet, WindowTensors | None]:
    """One split of `cfg.ethucy_scene` as positions (Windows), ATLAS windows (WindowSet) and,
    given a normaliser, tensors: the one ETH/UCY path for training, evaluation and the
    leave-one-scene-out experiment."""
    from xrdt.data.ethucy import load_split

    m = cfg.model
    w = load_split(root, cfg.ethucy_scene, split, obs_len=m.obs, pred_len=m.pred)
    ws = ethucy_windows(w.obs, w.future, w.neighbours, cfg.max_people)
    if norm is None:
        return w, ws, None
    return w, ws, WindowTensors.from_windows(ws, norm, None, m.scene_features)
