"""People on scripted constant-velocity paths who ignore the robot: an encounter for planner
tests and the predictor's unit checks (a `Crowd`, never a benchmark's human model: people who do
not react to the robot are not a test of human-aware navigation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ScriptedPedestrians:
    """People walking at constant velocity, ignoring the robot (a scripted encounter).

    starts: (H, 2) positions at t = 0 (m); velocities: (H, 2) (m/s); radius: body radius (m).
    """

    starts: np.ndarray
    velocities: np.ndarray
    radius: float = 0.3
    time: float = 0.0  # the crowd's clock, s (negative during the tracking pre-roll)

    def __post_init__(self) -> None:
        self.starts = np.asarray(self.starts, dtype=np.float64).reshape(-1, 2)
        self.velocities = np.asarray(self.velocities, dtype=np.float64).reshape(-1, 2)
        if self.starts.shape != self.velocities.shape:
            raise ValueError(
                f"starts {self.starts.shape} and velocities {self.velocities.shape} must match"
            )

    def positions(self, t: float) -> np.ndarray:
        """(H, 2) positions at time t (s)."""
        return self.starts + t * self.velocities

    # The crowd interface shared with SocialForceCrowd.
    def reset(self) -> None:
        self.time = 0.0

    @property
    def pos(self) -> np.ndarray:
        return self.positions(self.time)

    @property
    def vel(self) -> np.ndarray:
        return self.velocities

    @property
    def radii(self) -> np.ndarray:
        return np.full(len(self.starts), self.radius)

    def step(self, dt: float, **_: object) -> None:
        self.time += dt
