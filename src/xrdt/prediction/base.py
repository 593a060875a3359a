"""The predictor protocol shared by the Kalman filter, its calibrated form and ATLAS."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from xrdt.types import EgoObservation, Prediction


@runtime_checkable
class Predictor(Protocol):
    """Tracks people from observations and predicts their future positions.

    observe: positions of the people seen at time `stamp` (s), keyed by track id, each (2,) m;
             `ego`: headset frames of people who wear one, by track id (predictors that use
             only positions ignore it).
    predict: mean (H, horizon, 2) and covariance (H, horizon, 2, 2) for the tracked people at
             stamp + dt·(1..horizon), in the order of `track_ids()`.
    """

    def observe(
        self,
        stamp: float,
        positions: Mapping[int, np.ndarray],
        ego: Mapping[int, EgoObservation] | None = None,
    ) -> None: ...

    def predict(self, horizon: int, dt: float) -> Prediction: ...

    def track_ids(self) -> list[int]: ...


def checked_positions(stamp: float, positions: Mapping[int, np.ndarray]) -> dict[int, np.ndarray]:
    """The observation as float64 (2,) arrays by track id; ValueError naming the track (or the
    stamp) when a value is not finite or not a (2,) position. Shared by the predictors."""
    if not np.isfinite(stamp):
        raise ValueError(f"stamp must be finite, got {stamp}")
    out = {}
    for tid, pos in positions.items():
        p = np.asarray(pos, dtype=np.float64)
        if p.shape != (2,) or not np.isfinite(p).all():
            raise ValueError(f"position of track {tid} must be a finite (2,) array, got {pos!r}")
        out[tid] = p
    return out
