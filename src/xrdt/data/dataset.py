"""A lazy PyTorch dataset of windows over a folder of MCAP sessions."""

from __future__ import annotations

from bisect import bisect_right
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from xrdt.data.recording import read_session
from xrdt.data.sync import synchronise
from xrdt.data.windows import Normaliser, WindowSet, make_windows


class SessionWindows(Dataset):
    """Windows of the sessions `<folder>/<session_id>.mcap` listed for one split.

    Sessions are read and windowed on first use (then cached), so building the dataset is cheap;
    `len()` needs every session's window count and reads them all once. Items are dicts of tensors:
    H (T_obs, 3), P (T_obs, M, 17, 2), P_mask, C (T_obs,) frame indices, G (T_obs, 2), G_mask,
    target (T_pred, 3), and `session` (index into `session_ids`).
    """

    def __init__(
        self,
        folder: str | Path,
        session_ids: list[str],
        *,
        obs: int = 20,
        pred: int = 40,
        stride: int = 10,
        normaliser: Normaliser | None = None,
    ) -> None:
        self.folder = Path(folder)
        self.session_ids = list(session_ids)
        missing = [s for s in self.session_ids if not (self.folder / f"{s}.mcap").exists()]
        if missing:
            raise FileNotFoundError(f"sessions not found in {self.folder}: {', '.join(missing)}")
        self.obs, self.pred, self.stride = obs, pred, stride
        self.normaliser = normaliser
        self._cache: dict[int, WindowSet] = {}
        self._offsets: list[int] | None = None

    def windows(self, i: int) -> WindowSet:
        """Session i's windows, normalised when the dataset has a normaliser (the training
        pipeline's step, `Normaliser.normalise`)."""
        if i not in self._cache:
            session = read_session(self.folder / f"{self.session_ids[i]}.mcap")
            w = make_windows(synchronise(session), self.obs, self.pred, self.stride)
            self._cache[i] = self.normaliser.normalise(w) if self.normaliser is not None else w
        return self._cache[i]

    def _index(self) -> list[int]:
        if self._offsets is None:
            counts = [len(self.windows(i)) for i in range(len(self.session_ids))]
            self._offsets = np.concatenate([[0], np.cumsum(counts)]).astype(int).tolist()
        return self._offsets

    def __len__(self) -> int:
        return self._index()[-1]

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        off = self._index()
        if not 0 <= k < off[-1]:
            raise IndexError(f"window {k} out of range (0..{off[-1] - 1})")
        i = bisect_right(off, k) - 1
        w, j = self.windows(i), k - off[i]
        f = torch.float32
        return {
            "H": torch.as_tensor(w.H[j], dtype=f),
            "P": torch.as_tensor(w.P[j], dtype=f),
            "P_mask": torch.as_tensor(w.P_mask[j]),
            "C": torch.as_tensor(w.C[j]),
            "G": torch.as_tensor(w.G[j], dtype=f),
            "G_mask": torch.as_tensor(w.G_mask[j]),
            "target": torch.as_tensor(w.target[j], dtype=f),
            "session": torch.tensor(i),
        }
