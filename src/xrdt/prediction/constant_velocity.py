"""Constant-velocity extrapolation as a `Predictor` (the ETH/UCY convention: the last observed
displacement; `window` > 1 averages the last `window` displacements, which is less sensitive to
position noise). Deterministic: its predictions carry no covariance."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping

import numpy as np

from xrdt.prediction.base import checked_positions
from xrdt.types import EgoObservation, Prediction


class ConstantVelocityPredictor:
    """Per track, the mean velocity over its last `window` displacements, extrapolated from the
    last observed position. Tracks not seen for `max_age` s are dropped; a track seen once
    stands still."""

    def __init__(self, window: int = 1, max_age: float = 1.0) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1, got {window}")
        self.window, self.max_age = window, max_age
        self.tracks: dict[int, deque[tuple[float, np.ndarray]]] = {}
        self.stamp = 0.0

    def reset(self) -> None:
        self.tracks.clear()

    def observe(
        self,
        stamp: float,
        positions: Mapping[int, np.ndarray],
        ego: Mapping[int, EgoObservation] | None = None,
    ) -> None:
        for tid, p in checked_positions(stamp, positions).items():
            track = self.tracks.setdefault(tid, deque(maxlen=self.window + 1))
            track.append((float(stamp), p))
        self.stamp = float(stamp)
        for t in [t for t, tr in self.tracks.items() if stamp - tr[-1][0] > self.max_age]:
            del self.tracks[t]

    def track_ids(self) -> list[int]:
        return list(self.tracks)

    def predict(self, horizon: int, dt: float) -> Prediction:
        if not self.tracks:
            return Prediction(mean=np.zeros((0, horizon, 2)))
        k = np.arange(1, horizon + 1)[:, None]
        means = []
        for tr in self.tracks.values():
            (t0, p0), (t1, p1) = tr[0], tr[-1]
            n = len(tr) - 1  # displacements available, up to `window`
            # Displacement per step of the observations; the prediction is spaced dt.
            step = (p1 - p0) / n if n else np.zeros(2)
            obs_dt = (t1 - t0) / n if n else dt
            ahead = p1 + step * (self.stamp - t1) / obs_dt if n else p1
            means.append(ahead + step * (dt / obs_dt) * k)
        return Prediction(mean=np.stack(means))
