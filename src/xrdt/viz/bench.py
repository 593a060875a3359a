"""Benchmark figures: box plots of the paper's metrics, overlaid robot paths."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from xrdt.experiments.bench import LABELS, METHODS, PAPER_METRICS
from xrdt.geometry import World
from xrdt.viz import subplots
from xrdt.viz.world import draw_world


def box_plots(rows: list[dict[str, Any]], out: Path) -> Path:
    """One panel per paper metric, boxes per method, one figure row per pedestrian count."""
    peds = sorted({r["peds"] for r in rows})
    methods = [m for m in METHODS if any(r["method"] == m for r in rows)]
    fig, axes = subplots(
        len(peds),
        len(PAPER_METRICS),
        figsize=(3.2 * len(PAPER_METRICS), 3.0 * len(peds)),
        squeeze=False,
    )
    for i, n in enumerate(peds):
        for j, (key, label) in enumerate(PAPER_METRICS):
            ax = axes[i, j]
            data = []
            for m in methods:
                v = np.array(
                    [r[key] for r in rows if r["peds"] == n and r["method"] == m], dtype=float
                )
                data.append(v[np.isfinite(v)])
            ax.boxplot(data, tick_labels=[LABELS[m].replace(" w/", "\nw/") for m in methods])
            ax.set_title(f"{label}, {n} ped.", fontsize=9)
            ax.tick_params(axis="x", labelsize=6, rotation=30)
    fig.tight_layout()
    path = out / "boxplots.png"
    fig.savefig(path, dpi=110)
    return path


def overlaid_paths(
    trajs: dict[str, list[dict[str, Any]]], world: World, out: Path, peds: int
) -> Path:
    """Robot paths of every kept trial, one panel per method."""
    methods = [m for m in METHODS if m in trajs]
    fig, axes = subplots(len(methods), 1, figsize=(11, 1.9 * len(methods) + 0.5), squeeze=False)
    for ax, m in zip(axes[:, 0], methods, strict=True):
        draw_world(ax, world)
        for tr in trajs[m]:
            r = np.asarray(tr["robot"])
            ax.plot(r[:, 0], r[:, 1], "-", color="k", lw=0.6, alpha=0.5)
            p = np.asarray(tr["people"])
            for h in range(p.shape[1]):
                ax.plot(p[:, h, 0], p[:, h, 1], "-", color="tab:orange", lw=0.4, alpha=0.35)
        ax.set_title(
            f"{LABELS[m]} — robot (black) and people (orange), {len(trajs[m])} trials",
            fontsize=9,
            loc="left",
        )
    fig.tight_layout()
    path = out / f"paths_{peds}ped.png"
    fig.savefig(path, dpi=110)
    return path
