"""Residual covariance Σ_h(t) of a predictor, measured on held-out walks (PAPER.md, "HA-MPPI").

Residuals e_t = x_{t0+t} − x̂_t are expressed in each person's walking frame (along-track,
cross-track), since people in a corridor deviate far less sideways than along their path; the
covariance per horizon step is then rotated back to the world frame along each prediction's
direction by `CalibratedPredictor`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from xrdt.data.features import walking_yaws
from xrdt.prediction.base import Predictor
from xrdt.types import EgoObservation, Prediction


def _frame(mean: np.ndarray, current: np.ndarray) -> np.ndarray:
    """(2, 2) rotation whose first column is the predicted walking direction (x if standing)."""
    yaw = float(walking_yaws(np.asarray(mean)[None], np.asarray(current)[None], np.zeros(1))[0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def measure_residual_covariance(
    walks: Sequence[np.ndarray],
    make_predictor: Callable[[], Predictor],
    horizon: int,
    dt: float,
    history: int = 20,
    stride: int = 5,
) -> tuple[np.ndarray, int]:
    """Σ_h(t) in the walking frame, (horizon, 2, 2) m², and the number of windows used.

    walks: positions (T, 2) of one person each, sampled every dt seconds. Each window observes
    `history` frames with a fresh predictor and compares its prediction with the next `horizon`.
    """
    res = []
    for walk in walks:
        walk = np.asarray(walk, dtype=np.float64)
        for s in range(0, len(walk) - history - horizon + 1, stride):
            pred = make_predictor()
            for k in range(history):
                pred.observe(k * dt, {0: walk[s + k]})
            m = np.asarray(pred.predict(horizon, dt).mean)[0]
            truth = walk[s + history : s + history + horizon]
            R = _frame(m, walk[s + history - 1])
            res.append((truth - m) @ R)  # rows: (along, cross)
    if not res:
        raise ValueError("no complete window: walks are shorter than history + horizon")
    e = np.stack(res)  # (W, horizon, 2)
    cov = np.einsum("wti,wtj->tij", e, e) / len(e)
    return cov, len(e)


class _WalkingFrameWrapper:
    """A predictor wrapped to rework its covariance in each person's walking frame: passes
    observations on, remembers each track's last position, and gives the (2, 2) rotation whose
    first column is each track's predicted walking direction (`frames`)."""

    def __init__(self, base: Predictor) -> None:
        self.base = base
        self._last: dict[int, np.ndarray] = {}

    def observe(
        self,
        stamp: float,
        positions: Mapping[int, np.ndarray],
        ego: Mapping[int, EgoObservation] | None = None,
    ) -> None:
        self.base.observe(stamp, positions, ego)
        self._last.update({k: np.asarray(v, dtype=np.float64) for k, v in positions.items()})

    def track_ids(self) -> list[int]:
        return self.base.track_ids()

    def last_positions(self) -> dict[int, np.ndarray]:
        """Each track's last observed position (2,), m."""
        return {t: self._last[t].copy() for t in self.track_ids() if t in self._last}

    def frames(self, mean: np.ndarray) -> list[np.ndarray]:
        """Walking-frame rotations of the tracks, from their predicted mean (H, T, 2)."""
        return [
            _frame(mean[h, :, :2], self._last.get(tid, mean[h, 0, :2]))
            for h, tid in enumerate(self.track_ids())
        ]


class CalibratedPredictor(_WalkingFrameWrapper):
    """Wraps a predictor: its mean, with Σ_h(t) from measured residuals (walking frame) rotated
    along each person's predicted direction."""

    def __init__(self, base: Predictor, cov_walking_frame: np.ndarray) -> None:
        cov = np.asarray(cov_walking_frame, dtype=np.float64)
        if cov.ndim != 3 or cov.shape[1:] != (2, 2):
            raise ValueError(f"cov_walking_frame must have shape (T, 2, 2), got {cov.shape}")
        super().__init__(base)
        self.cov = cov

    def predict(self, horizon: int, dt: float) -> Prediction:
        if horizon > len(self.cov):
            raise ValueError(f"Σ_h(t) was measured for {len(self.cov)} steps, asked for {horizon}")
        p = self.base.predict(horizon, dt)
        mean = np.asarray(p.mean, dtype=np.float64)
        covs = [R @ self.cov[:horizon] @ R.T for R in self.frames(mean)]
        cov = np.stack(covs) if covs else np.zeros((0, horizon, 2, 2))
        return Prediction(mean=mean, cov=cov)


class ScaledCovariance(_WalkingFrameWrapper):
    """Wraps a predictor with a covariance: its mean, and its Σ(t) scaled per horizon step in each
    person's walking frame, Σ' = R D Rᵀ Σ R D Rᵀ with D = diag(√a_t, √c_t) (a: along-track,
    c: cross-track variance factor). `scales`: (T, 2); factors fitted on closed-loop residuals
    (experiments/calibration.py) make the predicted spread match what people did."""

    def __init__(self, base: Predictor, scales: np.ndarray) -> None:
        sc = np.asarray(scales, dtype=np.float64)
        if sc.ndim != 2 or sc.shape[1] != 2:
            raise ValueError(f"scales must have shape (T, 2), got {sc.shape}")
        if not np.isfinite(sc).all() or (sc <= 0).any():
            raise ValueError("scales must be finite and positive")
        super().__init__(base)
        self.scales = sc

    def predict(self, horizon: int, dt: float) -> Prediction:
        if horizon > len(self.scales):
            raise ValueError(f"scales cover {len(self.scales)} steps, asked for {horizon}")
        p = self.base.predict(horizon, dt)
        if p.cov is None:
            raise ValueError("ScaledCovariance needs a predictor with a covariance")
        mean = np.asarray(p.mean, dtype=np.float64)
        cov = np.array(p.cov, dtype=np.float64)
        root = np.sqrt(self.scales[:horizon])
        for h, R in enumerate(self.frames(mean)):
            D = root[:, :, None] * np.eye(2)  # (T, 2, 2)
            S = R @ D @ R.T  # (T, 2, 2)
            cov[h] = S @ cov[h] @ np.swapaxes(S, -1, -2)
        return Prediction(mean=mean, cov=cov)
