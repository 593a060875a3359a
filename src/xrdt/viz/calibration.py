"""Figures of the chance constraint's calibration (experiments/calibration.py): a reliability
diagram per predictor and the 95%-ellipse coverage per horizon second."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.experiments.calibration import bin_interval
from xrdt.viz import subplots


def reliability_diagram(conditions: dict[str, dict[str, dict[str, Any]]], out: Path) -> Path:
    """conditions: {predictor: {variant label: summarise_calibration(...)}}; one panel per
    predictor, observed vs predicted probability per bin on log axes, with per-bin 95%
    intervals (`bin_interval`: the episode bootstrap where the bin saw events, widened to the
    Wilson interval, which alone bounds a bin without events from above)."""
    preds = list(conditions)
    fig, axes = subplots(1, len(preds), figsize=(4.6 * len(preds), 4.4), squeeze=False)
    floor = 1e-7  # zero observed frequencies are drawn on the floor (open markers)
    for ax, pred in zip(axes[0], preds, strict=True):
        ax.plot([floor, 1], [floor, 1], color="0.6", lw=1, ls="--", label="perfect calibration")
        for j, (label, s) in enumerate(conditions[pred].items()):
            rel = s["reliability"]
            n = np.asarray(rel["n"], dtype=float)
            x = np.asarray(rel["predicted"], dtype=float)
            k = np.asarray(rel["events"], dtype=float)
            # A bin at P = 0 (g(P) = 0 after an isotonic recalibration) has no place on log
            # axes; a line to it would run flat across the panel.
            keep = (n > 0) & (x > 0)
            color = f"C{j}"
            obs = np.where(k > 0, k / np.maximum(n, 1), floor)
            lo_hi = np.array([bin_interval(rel, b) for b in range(len(n))])
            for xi, oi, (lo, hi), ki, ok in zip(x, obs, lo_hi, k, keep, strict=True):
                if not ok:
                    continue
                ax.plot([xi, xi], [max(lo, floor), max(hi, floor)], color=color, lw=1, alpha=0.6)
                ax.plot(xi, oi, "o", color=color, mfc=color if ki > 0 else "white", ms=5, zorder=3)
            ax.plot(x[keep], obs[keep], color=color, lw=1.2, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(floor, 1)
        ax.set_ylim(floor * 0.7, 1)
        ax.set_xlabel("predicted collision probability (bin mean)")
        ax.set_ylabel("observed frequency")
        ax.set_title(pred)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    title = (
        "Reliability of the chance constraint in closed loop, all σ of a variant pooled "
        "(open marker: no event in the bin; bins at P = 0 not drawn)"
    )
    fig.suptitle(textwrap.fill(title, width=int(40 * len(preds))), fontsize=10)
    fig.tight_layout()
    path = out / "reliability.png"
    fig.savefig(path, dpi=130)
    return path


def coverage_plot(conditions: dict[str, dict[str, dict[str, Any]]], out: Path) -> Path:
    """95%-ellipse coverage per horizon second for every (predictor, variant)."""
    fig, ax = subplots(figsize=(5.6, 4.0))
    ax.axhline(0.95, color="0.5", ls="--", lw=1, label="nominal 0.95")
    for pred, variants in conditions.items():
        for label, s in variants.items():
            cov = np.asarray(s["coverage95"], dtype=float)
            sec = np.arange(1, len(cov) + 1)
            ls = ("-", "--", ":", "-.")[list(variants).index(label) % 4]
            ax.plot(
                sec,
                cov,
                marker="o",
                ls=ls,
                color=f"C{list(conditions).index(pred)}",
                label=f"{pred}, {label}",
            )
    ax.set_xlabel("horizon second")
    ax.set_ylabel("fraction of true positions inside the 95% ellipse")
    ax.set_ylim(0, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "coverage.png"
    fig.savefig(path, dpi=130)
    return path
