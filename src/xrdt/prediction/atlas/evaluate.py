"""Predicting with a trained ATLAS and measuring its errors: ADE/FDE, per-second error, Σ_h(t),
and the constant-velocity and Kalman baselines on the same windows (`xrdt eval --run`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from xrdt.data.features import to_heading_frame, walking_yaws
from xrdt.data.splits import read_manifest, split_ids
from xrdt.data.windows import Normaliser
from xrdt.prediction.atlas.data import (
    WindowTensors,
    data_kind,
    ethucy_split,
    load_sessions,
    split_tensors,
)
from xrdt.prediction.atlas.model import ATLAS, ATLASBatch, quantize_int8
from xrdt.prediction.atlas.run import load_run
from xrdt.prediction.base import Predictor


def _model_inputs(data: WindowTensors, idx: Any, device: str) -> tuple[ATLASBatch, torch.Tensor]:
    return data.batch(idx, device)


@torch.no_grad()
def predict(
    model: ATLAS,
    data: WindowTensors,
    norm: Normaliser,
    batch_size: int = 256,
    use_cache: bool = True,
    device: str = "cpu",
) -> np.ndarray:
    """Autoregressive predictions (W, T_pred, 3) in metres / rad, in the target frame."""
    model.eval()
    out = []
    for i in range(0, len(data), batch_size):
        b, _ = _model_inputs(data, slice(i, i + batch_size), device)
        out.append(model.generate(b, use_cache=use_cache).cpu().numpy())
    if not out:
        return np.zeros((0, model.cfg.pred, model.cfg.output_features))
    return norm.invert("target", np.concatenate(out).astype(np.float64))


def errors(pred: np.ndarray, data: WindowTensors, norm: Normaliser) -> np.ndarray:
    """Per-window, per-step position errors (W, T_pred) in m."""
    truth = norm.invert("target", data.target.numpy().astype(np.float64))
    return np.linalg.norm(pred[..., :2] - truth[..., :2], axis=-1)


def residual_covariance(
    pred: np.ndarray, data: WindowTensors, norm: Normaliser, frame: str = "walking"
) -> np.ndarray:
    """Σ_h(t) (T_pred, 2, 2) m²: second moment of the position error per horizon step, in each
    window's walking frame (`frame="walking"`, `run.FRAMES`) or its heading frame ("heading",
    the frame the windows are in: x forward along the last observed pose)."""
    if frame not in ("walking", "heading"):
        raise ValueError(f"frame must be walking or heading, got {frame!r}")
    truth = norm.invert("target", data.target.numpy().astype(np.float64))
    e = truth[..., :2] - pred[..., :2]
    if frame == "walking":
        zero = np.zeros(len(pred))
        yaw = walking_yaws(pred[..., :2], np.zeros((len(pred), 2)), zero)
        e = to_heading_frame(e, yaw[:, None])
    return np.einsum("wti,wtj->tij", e, e) / max(len(e), 1)


def summary(err: np.ndarray, dt: float) -> dict[str, Any]:
    """ADE, FDE and the mean error at each whole second of the horizon."""
    per_step = err.mean(0)
    secs = {
        f"{(k + 1) * dt:.1f}s": float(per_step[k])
        for k in range(len(per_step))
        if abs(((k + 1) * dt) % 1.0) < 1e-6 or abs(((k + 1) * dt) % 1.0 - 1.0) < 1e-6
    }
    return {
        "ade": float(err.mean()),
        "fde": float(err[:, -1].mean()),
        "per_second": secs,
        "windows": len(err),
    }


def observed_positions(data: WindowTensors, norm: Normaliser) -> np.ndarray:
    """(W, T_obs + 1, 2) observed positions in the last pose's frame (the last is the origin),
    rebuilt from the ego-motion stream H."""
    d = norm.invert("H", data.H.numpy().astype(np.float64))[..., :2]
    back = np.cumsum(d[:, ::-1], axis=1)[:, ::-1]  # sum of displacements after each frame
    return np.concatenate([-back, np.zeros((len(d), 1, 2))], 1)


def baselines(data: WindowTensors, norm: Normaliser, dt: float) -> dict[str, np.ndarray]:
    """Predicted positions (W, T_pred, 2) of the baselines from the observed ego-motion alone:
    CV (the last displacement), CV-3 (the mean of the last three) and KF (the constant-velocity
    Kalman filter over the observed positions)."""
    from xrdt.prediction.constant_velocity import ConstantVelocityPredictor
    from xrdt.prediction.evaluation import predict_windows
    from xrdt.prediction.kalman import KalmanPredictor

    obs = observed_positions(data, norm)
    n = data.target.shape[1]
    makers: dict[str, Callable[[], Predictor]] = {
        "CV": ConstantVelocityPredictor,
        "CV-3": lambda: ConstantVelocityPredictor(window=3),
        "KF": KalmanPredictor,
    }
    return {name: predict_windows(make, obs, n, dt) for name, make in makers.items()}


def baseline_summaries(data: WindowTensors, norm: Normaliser, dt: float) -> dict[str, Any]:
    """`summary` of each baseline on the same windows."""
    truth = norm.invert("target", data.target.numpy().astype(np.float64))[..., :2]
    return {
        name: summary(np.linalg.norm(p - truth, axis=-1), dt)
        for name, p in baselines(data, norm, dt).items()
    }


# -------------------------------------------------------------------------------- training


def evaluate_run(
    run: str | Path, data: str | Path | None = None, split: str = "test", int8: bool = False
) -> dict[str, Any]:
    """ADE/FDE and per-second error of a run on one split of a data folder (int8: of its
    dynamically int8-quantised copy, `quantize_int8`). Without `data`, the folder the run was
    trained on (from its manifest). The data must be of the kind the run was trained on."""
    r = load_run(run)
    cfg = r.config
    trained_kind = r.data.get("data") or (cfg.data if cfg.data != "auto" else None)
    if data is None:
        if "folder" not in r.data:
            raise ValueError(
                f"give the data to evaluate {run} on (--data): its manifest does not "
                "record the training data"
            )
        data = Path(r.data["folder"])
        if not data.exists():
            raise FileNotFoundError(
                f"{run} was trained on {data}, which does not exist from here: give --data"
            )
    folder = Path(data)
    if not folder.is_dir():
        raise FileNotFoundError(f"data folder not found: {folder}")
    kind = data_kind(folder, cfg.model_copy(update={"data": "auto"}))
    if trained_kind and kind != trained_kind:
        raise ValueError(
            f"{run} was trained on {trained_kind} data, but {folder} holds {kind} data"
        )
    if kind == "ethucy":
        # The run's normalisation statistics, not ones fitted here.
        tensors = ethucy_split(folder, cfg, split, r.normaliser)[2]
        assert tensors is not None
        windows = tensors
    else:
        splits = read_manifest(folder / "splits.json")
        sessions = load_sessions(
            folder,
            split_ids(splits, split, str(folder)),
            obs=cfg.model.obs,
            pred=cfg.model.pred,
            stride=cfg.eval_stride,
            max_people=cfg.max_people,
        )
        windows = split_tensors(
            sessions,
            r.normaliser,
            r.autoencoder,
            cfg.model.scene_features,
            f"the {split} split of {folder}",
        )
    model = quantize_int8(r.model) if int8 else r.model
    pred = predict(model, windows, r.normaliser, cfg.eval_batch_size)
    dt = cfg.model.dt
    return {
        **summary(errors(pred, windows, r.normaliser), dt),
        "data": str(folder),
        "baselines": baseline_summaries(windows, r.normaliser, dt),
    }
