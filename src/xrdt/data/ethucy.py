"""ETH/UCY pedestrian benchmark in the standard leave-one-scene-out layout.

Layout (as in Social-GAN / Trajectron++): `<root>/<scene>/{train,val,test}/*.txt`, each a
tab-separated table of `frame_id ped_id x y` (metres) with a frame step of 10 = 0.4 s (2.5 Hz).
The standard protocol cuts sequences of 8 observed + 12 predicted frames with stride one frame and
keeps the agents present in all 20 frames of a sequence (`min_agents=1`: a sequence with a single
such agent counts too, which is what reproduces the constant-velocity reference of PAPER.md).
Reading and windowing are `xrdt.data.trajectories` (the user's own files go through the same
code); a window never spans a gap in time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xrdt.data.trajectories import Windows, read_table, sequences, windows_of

__all__ = [
    "ENV",
    "FRAME_DT",
    "SCENES",
    "Windows",
    "ethucy_root",
    "load_split",
    "read_file",
    "resample",
    "sequences",
]

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
FRAME_DT = 0.4  # s between annotated frames
ENV = "XRDT_ETHUCY"  # where the split tree is when no folder is given


def ethucy_root(root: str | Path | None = None) -> Path:
    """`root`, else $XRDT_ETHUCY; FileNotFoundError saying how to give one when neither is."""
    import os

    if root is not None:
        return Path(root)
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    raise FileNotFoundError(
        f"no ETH/UCY data given: pass --data DIR (the split tree <scene>/<split>/*.txt) or "
        f"set {ENV}"
    )


def read_file(path: str | Path) -> np.ndarray:
    """(R, 4) float array of [step, ped, x, y] (step: frame number / 10). Raises ValueError
    naming the file when malformed (see `xrdt.data.trajectories.read_table`)."""
    return read_table(path, FRAME_DT).as_frames()


def load_split(
    root: str | Path | None,
    scene: str,
    split: str = "test",
    obs_len: int = 8,
    pred_len: int = 12,
    resample_hz: float | None = None,
) -> Windows:
    """Windows of one scene's split. `resample_hz` (e.g. 10) interpolates every window linearly
    onto a finer grid (obs_len and pred_len then count frames of the new rate)."""
    folder = ethucy_root(root) / scene / split
    if not folder.is_dir():
        raise FileNotFoundError(f"no ETH/UCY split folder {folder}")
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise ValueError(f"{folder} has no .txt files")
    w = windows_of([read_table(p, FRAME_DT) for p in files], obs_len, pred_len)
    return resample(w, resample_hz) if resample_hz else w


def resample(w: Windows, hz: float) -> Windows:
    """Linear interpolation of every window onto a grid of 1/hz s (same time span)."""
    factor = FRAME_DT * hz
    if abs(factor - round(factor)) > 1e-9 or factor < 1:
        raise ValueError(f"resample rate {hz} Hz must be an integer multiple of 2.5 Hz")
    k = round(factor)
    full = np.concatenate([w.obs, w.future], axis=1)  # (A, T, 2)
    T = full.shape[1]
    t_old = np.arange(T)
    t_new = np.arange(0, (T - 1) * k + 1) / k
    interp = (
        np.stack(
            [
                np.stack([np.interp(t_new, t_old, full[a, :, d]) for d in range(2)], -1)
                for a in range(len(full))
            ]
        )
        if len(full)
        else np.zeros((0, len(t_new), 2))
    )
    n_obs = (w.obs.shape[1] - 1) * k + 1
    nb = w.neighbours
    if nb.size:
        nb_new = (
            np.stack(
                [
                    np.interp(
                        np.arange(0, (nb.shape[2] - 1) * k + 1) / k, np.arange(nb.shape[2]), x
                    )
                    for x in nb.reshape(-1, nb.shape[2], 2)
                    .transpose(0, 2, 1)
                    .reshape(-1, nb.shape[2])
                ]
            )
            .reshape(nb.shape[0], nb.shape[1], 2, -1)
            .transpose(0, 1, 3, 2)
        )
    else:
        nb_new = np.zeros((len(full), 0, n_obs, 2))
    return Windows(interp[:, :n_obs], interp[:, n_obs:], nb_new, w.files, 1.0 / hz)
