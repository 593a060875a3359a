"""Evaluating predictors on windows of observed / future positions (e.g. ETH/UCY)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.catalog import PREDICTORS as _PREDICTORS
from xrdt.prediction.base import Predictor
from xrdt.prediction.metrics import ade, fde, heading_error


def predict_windows(
    make: Callable[[], Predictor], obs: np.ndarray, pred_len: int, dt: float
) -> np.ndarray:
    """Run a live predictor over windows: window a's observed track obs[a] (A, T_obs, 2) is
    track a, observed every dt; returns the predicted positions (A, pred_len, 2). The one
    interface for offline evaluation and the closed loop (`Predictor`)."""
    predictor = make()
    A, T = obs.shape[:2]
    for k in range(T):
        predictor.observe(k * dt, {a: obs[a, k] for a in range(A)})
    pred = predictor.predict(pred_len, dt)
    mean = np.asarray(pred.mean)[..., :2]
    ids = predictor.track_ids()
    if ids != list(range(A)):  # restore window order
        mean = mean[np.argsort(ids)]
    return mean


# Offline predictors by name (`xrdt eval --predictor`): factories of `Predictor`s, evaluated on
# windows by `predict_windows`.
PREDICTORS = _PREDICTORS  # `xrdt.catalog.PREDICTORS`


def evaluate(name: str, obs: np.ndarray, future: np.ndarray, dt: float) -> dict[str, float]:
    """ADE, FDE (m) and final heading error (rad) of a named predictor."""
    check_predictors([name])
    if len(obs) == 0:
        raise ValueError("no windows to evaluate")
    pred = predict_windows(PREDICTORS.get(name), obs, future.shape[1], dt)
    return {
        "ade": ade(pred, future),
        "fde": fde(pred, future),
        "heading_error_rad": heading_error(pred, future, obs[:, -1]),
        "windows": len(obs),
    }


def check_predictors(names: Sequence[str]) -> list[str]:
    """The names, or ValueError naming the first unknown one (checked before loading data)."""
    names = list(names)
    if not names:
        raise ValueError(f"no predictor given; choose from {PREDICTORS.choices()}")
    for n in names:
        PREDICTORS.check(n)
    return names


def evaluate_trajectories(
    path: str | Path,
    predictors: Sequence[str] = ("cv", "kf"),
    *,
    dt: float | None = None,
    obs: int = 8,
    pred: int = 12,
    scene_name: str | None = None,
) -> dict[str, Any]:
    """ADE/FDE of predictors on the user's own trajectory file or folder
    (`xrdt.data.trajectories` formats). One row per file (named by its stem, or `scene_name`
    for a single file) with its window count, plus "all" over every window of a folder.

    Returns {"rows": {name: {"windows": n, predictor: {"ade", "fde", ...}}}, "dt", "obs",
    "pred", "warnings"}; raises ValueError for no windows at all (never NaN results)."""
    from xrdt.data.trajectories import (
        no_window_message,
        read_table,
        trajectory_files,
        windows_of,
    )

    names = check_predictors(predictors)
    if obs < 2 or pred < 1:
        raise ValueError(f"need obs >= 2 and pred >= 1 frames, got {obs} and {pred}")
    files = trajectory_files(path)
    tables = [read_table(p, dt) for p in files]
    dts = {round(t.dt, 9) for t in tables}
    if len(dts) > 1:
        raise ValueError(f"the files of {path} have different time steps: {sorted(dts)} s")
    rows: dict[str, dict[str, Any]] = {}
    windows = []
    for t in tables:
        w = windows_of([t], obs, pred)
        windows.append(w)
        name = scene_name if (scene_name and len(tables) == 1) else t.path.stem
        if name in rows:
            name = str(t.path)
        rows[name] = {"windows": len(w)}
        if len(w):
            rows[name].update({p: evaluate(p, w.obs, w.future, w.dt) for p in names})
    total = sum(len(w) for w in windows)
    if total == 0:
        raise ValueError(no_window_message(path, obs, pred, tables))
    if len(tables) > 1:
        obs_all = np.concatenate([w.obs for w in windows if len(w)])
        fut_all = np.concatenate([w.future for w in windows if len(w)])
        rows[scene_name or "all"] = {
            "windows": total,
            **{p: evaluate(p, obs_all, fut_all, tables[0].dt) for p in names},
        }
    return {
        "path": str(path),
        "dt": tables[0].dt,
        "obs": obs,
        "pred": pred,
        "rows": rows,
        "warnings": [m for t in tables for m in t.warnings],
    }


def evaluate_ethucy(root: str | Path | None, predictors: Sequence[str]) -> dict[str, Any]:
    """Predictors on the five ETH/UCY leave-one-scene-out test splits: {"scenes": {scene:
    {"windows", predictor: {...}}}, "average": {predictor: {"ade", "fde"}}} (mean of scenes).
    `root` None: $XRDT_ETHUCY."""
    from xrdt.data.ethucy import SCENES, ethucy_root, load_split

    names = check_predictors(predictors)
    root = ethucy_root(root)
    scenes: dict[str, dict[str, Any]] = {}
    for scene in SCENES:
        w = load_split(root, scene, "test")
        scenes[scene] = {
            "windows": len(w),
            **{p: evaluate(p, w.obs, w.future, w.dt) for p in names},
        }
    average = {
        p: {k: float(np.mean([r[p][k] for r in scenes.values()])) for k in ("ade", "fde")}
        for p in names
    }
    return {"root": str(root), "scenes": scenes, "average": average}
