"""Constant-velocity Kalman filter predictor (the paper's baseline predictor).

Per person and axis the state is (position, velocity) with a white-noise acceleration model of
spectral density q (m²/s³): over a step τ, F = [[1, τ], [0, 1]] and Q = q·[[τ³/3, τ²/2], [τ²/2, τ]];
positions are measured with noise std `measurement_std`. The x and y axes share these parameters
and are independent, so every predicted position covariance is isotropic, Σ(t) = s_t² I.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.prediction.base import checked_positions
from xrdt.types import EgoObservation, Prediction


class KalmanConfig(BaseModel):
    """Noise parameters of the constant-velocity Kalman filter."""

    model_config = ConfigDict(extra="forbid")

    accel_psd: float = Field(
        0.01,
        gt=0,
        description="q, white-noise acceleration spectral density, m²/s³ (0.01 gives a position "
        "std of 0.23 m at 2 s and 0.55 m at 4 s for a tracked walker)",
    )
    measurement_std: float = Field(0.05, gt=0, description="position measurement std, m")
    initial_velocity_std: float = Field(1.0, gt=0, description="prior velocity std, m/s")
    max_age: float = Field(1.0, gt=0, description="drop a track unseen for this long, s")


@dataclass
class ConstantVelocityKF:
    """One person's filter. Both axes share the 2×2 covariance P (position, velocity)."""

    config: KalmanConfig
    stamp: float
    x: np.ndarray  # (2, 2): rows = axis (x, y), columns = (position, velocity)
    P: np.ndarray  # (2, 2) covariance of (position, velocity), the same for both axes

    @staticmethod
    def start(config: KalmanConfig, stamp: float, position: np.ndarray) -> ConstantVelocityKF:
        pos = np.asarray(position, dtype=np.float64)
        x = np.stack((pos, np.zeros(2)), axis=1)
        P = np.diag([config.measurement_std**2, config.initial_velocity_std**2])
        return ConstantVelocityKF(config, float(stamp), x, P)

    def _propagate(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        F = np.array([[1.0, tau], [0.0, 1.0]])
        q = self.config.accel_psd
        Q = q * np.array([[tau**3 / 3, tau**2 / 2], [tau**2 / 2, tau]])
        return self.x @ F.T, F @ self.P @ F.T + Q

    def update(self, stamp: float, position: np.ndarray) -> None:
        tau = float(stamp) - self.stamp
        if tau < 0:
            raise ValueError(f"observation at {stamp} s is older than the track's {self.stamp} s")
        x, P = self._propagate(tau) if tau > 0 else (self.x, self.P)
        R = self.config.measurement_std**2
        S = P[0, 0] + R
        K = P[:, 0] / S  # (2,) gain for (position, velocity)
        innov = np.asarray(position, dtype=np.float64) - x[:, 0]  # (2,) per axis
        self.x = x + innov[:, None] * K[None, :]
        self.P = P - np.outer(K, P[0, :])
        self.stamp = float(stamp)

    def predict(self, horizon: int, dt: float, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Mean (horizon, 2) and isotropic position variance (horizon,) at now + dt·(1..horizon)."""
        taus = (now - self.stamp) + dt * np.arange(1, horizon + 1)
        q = self.config.accel_psd
        pos = self.x[:, 0][None, :] + taus[:, None] * self.x[:, 1][None, :]
        P = self.P
        var = P[0, 0] + 2 * taus * P[0, 1] + taus**2 * P[1, 1] + q * taus**3 / 3
        return pos, var


class KalmanPredictor:
    """Multi-person constant-velocity Kalman predictor implementing `Predictor`."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.config = config if config is not None else KalmanConfig()
        self.tracks: dict[int, ConstantVelocityKF] = {}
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
            if tid in self.tracks:
                self.tracks[tid].update(stamp, p)
            else:
                self.tracks[tid] = ConstantVelocityKF.start(self.config, stamp, p)
        self.stamp = float(stamp)
        stale = [t for t, kf in self.tracks.items() if stamp - kf.stamp > self.config.max_age]
        for t in stale:
            del self.tracks[t]

    def track_ids(self) -> list[int]:
        return list(self.tracks)

    def predict(self, horizon: int, dt: float) -> Prediction:
        if not self.tracks:
            return Prediction.empty(horizon)
        means, covs = [], []
        eye = np.eye(2)
        for kf in self.tracks.values():
            m, var = kf.predict(horizon, dt, self.stamp)
            means.append(m)
            covs.append(var[:, None, None] * eye)
        return Prediction(mean=np.stack(means), cov=np.stack(covs))
