"""ATLAS figures: training curves, predictions on the sharpest turns."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from xrdt.viz import subplots


def loss_figure(history: list[dict[str, float]], path: Path, title: str = "") -> Path:
    ep = [h["epoch"] for h in history]
    fig, ax = subplots(figsize=(6, 3.6))
    ax.plot(ep, [h["train_loss"] for h in history], label="train loss")
    ax.plot(ep, [h["val_loss"] for h in history], label="val loss")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax2 = ax.twinx()
    ax2.plot(ep, [h["val_ade"] for h in history], "k--", label="val ADE (autoregressive)")
    ax2.set_ylabel("val ADE (m)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper right")
    ax.set_title(title or "ATLAS training")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def turning_windows(truth: np.ndarray, count: int = 3, min_path: float = 2.0) -> list[int]:
    """Indices of the test windows with the largest turn of the future path (heading of its first
    second vs its last second), among futures longer than min_path (m)."""
    d0 = truth[:, 9] - truth[:, 0]
    d1 = truth[:, -1] - truth[:, -11]
    a = np.abs(
        np.angle(np.exp(1j * (np.arctan2(d1[:, 1], d1[:, 0]) - np.arctan2(d0[:, 1], d0[:, 0]))))
    )
    length = np.linalg.norm(np.diff(truth, axis=1), axis=-1).sum(1)
    a[length < min_path] = -1
    return [int(i) for i in np.argsort(-a)[:count]]


def turning_figure(
    obs: np.ndarray, truth: np.ndarray, preds: dict[str, np.ndarray], path: Path
) -> Path:
    """obs (W, T_obs+1, 2), truth (W, T_pred, 2), preds name → (W, T_pred, 2), all in the last
    observed pose's frame (x forward, y left). Draws the three sharpest turns."""
    idx = turning_windows(truth)
    fig, axes = subplots(1, len(idx), figsize=(4.2 * len(idx), 4.2))
    axes = np.atleast_1d(axes)
    colours = matplotlib.colormaps["tab10"](np.linspace(0, 1, 10))
    for ax, i in zip(axes, idx, strict=True):
        ax.plot(obs[i, :, 0], obs[i, :, 1], "k.-", ms=3, label="observed (2 s)")
        ax.plot(truth[i, :, 0], truth[i, :, 1], "k--", lw=2, label="ground truth (4 s)")
        for c, (name, p) in zip(colours, preds.items(), strict=False):
            err = float(np.linalg.norm(p[i] - truth[i], axis=-1).mean())
            lw = 2.2 if name.startswith("ATLAS") else 1.2
            ax.plot(p[i, :, 0], p[i, :, 1], color=c, lw=lw, label=f"{name} ({err:.2f} m)")
        # Frame the observed and true paths; a prediction that runs off is clipped, not zoomed.
        pts = np.concatenate([obs[i], truth[i]])
        lo, hi = pts.min(0) - 1.5, pts.max(0) + 1.5
        half = max(hi - lo) / 2
        mid = (lo + hi) / 2
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_aspect("equal")
        ax.set_xlabel("x, forward (m)")
        ax.set_ylabel("y, left (m)")
        ax.set_title(f"test window {i}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="best")
    fig.suptitle("Predictions on turning test windows (last observed pose's frame; ADE in legend)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path
