"""ATLAS inputs as tensors: from folders of MCAP sessions (all four streams) or from ETH/UCY
(ego-motion and neighbours only).

`WindowTensors` holds one split, normalised, ready for batching:
H (W, T_obs, 3), P (W, T_obs, M, F_p), P_mask (W, T_obs, M), C (W, T_obs, F_c), C_mask (W, T_obs),
G (W, T_obs, 2), G_mask (W, T_obs), target (W, T_pred, 3) — (x, y, θ) relative to the last
observed pose, in its heading frame.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from xrdt.data.recording import read_session
from xrdt.data.sync import synchronise, wrap
from xrdt.data.windows import Normaliser, WindowSet, make_windows


@dataclass
class WindowTensors:
    H: Tensor
    P: Tensor
    P_mask: Tensor
    C: Tensor
    C_mask: Tensor
    G: Tensor
    G_mask: Tensor
    target: Tensor

    def __len__(self) -> int:
        return int(self.H.shape[0])

    def batch(self, idx: Tensor | slice, device: str | torch.device = "cpu") -> dict[str, Tensor]:
        return {f.name: getattr(self, f.name)[idx].to(device) for f in fields(self)}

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
    merged = WindowSet(*[np.concatenate([getattr(w, f.name) for w in ws]) for f in fields(ws[0])])
    return Normaliser.fit(merged)


def session_tensors(
    data: SessionData, norm: Normaliser, codes: np.ndarray | None, code_size: int
) -> WindowTensors:
    """Normalised tensors of one session; codes (F, code_size) are the scene codes of its frames
    (None: the scene stream is empty, C_mask all False)."""
    w = data.windows
    f = torch.float32
    n, T = w.H.shape[:2]
    P = norm.apply("P", w.P) * w.P_mask[..., None, None]
    C_mask = w.C >= 0 if codes is not None else np.zeros_like(w.C, bool)
    C = np.zeros((n, T, code_size), np.float32)
    if codes is not None and C_mask.any():
        C[C_mask] = codes[w.C[C_mask]]
    return WindowTensors(
        H=torch.as_tensor(norm.apply("H", w.H), dtype=f),
        P=torch.as_tensor(P.reshape(n, T, P.shape[2], -1), dtype=f),
        P_mask=torch.as_tensor(w.P_mask),
        C=torch.as_tensor(C),
        C_mask=torch.as_tensor(C_mask),
        G=torch.as_tensor(norm.apply("G", w.G) * w.G_mask[..., None], dtype=f),
        G_mask=torch.as_tensor(w.G_mask),
        target=torch.as_tensor(norm.apply("target", w.target), dtype=f),
    )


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
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]

    def rot(v: np.ndarray) -> np.ndarray:  # (A, ..., 2) into each agent's last heading frame
        cc = c.reshape((A,) + (1,) * (v.ndim - 2))
        ss = s.reshape((A,) + (1,) * (v.ndim - 2))
        return np.stack([cc * v[..., 0] + ss * v[..., 1], -ss * v[..., 0] + cc * v[..., 1]], -1)

    dth = wrap(np.diff(heading, axis=1, prepend=heading[:, :1]))
    H = np.concatenate([rot(d), dth[..., None]], -1)
    rel = future - obs[:, -1:, :]
    fd = np.diff(np.concatenate([obs[:, -1:], future], 1), axis=1)
    fth = np.arctan2(fd[..., 1], fd[..., 0])
    fth = np.where(np.linalg.norm(fd, axis=-1) < 1e-3, th[:, None], fth)
    target = np.concatenate([rot(rel), wrap(fth - th[:, None])[..., None]], -1)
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
    th = _headings(obs)[1][:, -1]
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    x, y = pred[..., 0], pred[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], -1) + obs[:, -1:, :]
