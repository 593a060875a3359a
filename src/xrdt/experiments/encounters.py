"""Fixed encounter snapshots for benchmarks and tests of a single planner step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrdt.geometry import World
from xrdt.prediction.kalman import KalmanConfig, KalmanPredictor
from xrdt.types import Prediction


@dataclass
class Encounter:
    """World, robot state (3,), goal (2,) and the people's prediction for one planner step."""

    world: World
    state: np.ndarray
    goal: np.ndarray
    prediction: Prediction
    people: np.ndarray  # (H, 2) current positions


def oncoming_encounter(
    num_people: int = 2, horizon: int = 40, dt: float = 0.1, corridor_width: float = 3.5
) -> Encounter:
    """The robot at the origin heading +x in a corridor; people walk towards it at 1.0–1.2 m/s,
    3–5 m ahead and offset to either side. Their prediction comes from the constant-velocity
    Kalman filter after 2 s of tracking (isotropic covariance growing with the horizon)."""
    if not 0 <= num_people <= 4:
        raise ValueError(f"num_people must be in 0..4, got {num_people}")
    starts = np.array([[3.0, 0.5], [5.0, -0.6], [7.0, 0.2], [9.0, -0.3]])[:num_people]
    vel = np.array([[-1.2, 0.0], [-1.0, 0.0], [-1.1, 0.05], [-0.9, 0.0]])[:num_people]
    kf = KalmanPredictor(KalmanConfig())
    for i in range(-20, 1):
        t = i * dt
        kf.observe(t, {j: starts[j] + t * vel[j] for j in range(num_people)})
    return Encounter(
        world=World.corridor(length=22.0, width=corridor_width, x0=-2.0),
        state=np.zeros(3),
        goal=np.array([12.0, 0.0]),
        prediction=kf.predict(horizon, dt),
        people=starts.copy(),
    )
