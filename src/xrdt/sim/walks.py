"""Simulated walks without a robot, and the Kalman predictor's Σ_h(t) measured on them (the
planner's residual covariance until ATLAS provides its own). The estimator itself is
`prediction.residuals.measure_residual_covariance`; this module supplies the walks, which need
`sim` (which `prediction` must not import)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from xrdt.diskcache import cached_array
from xrdt.prediction.kalman import KalmanPredictor
from xrdt.prediction.residuals import measure_residual_covariance
from xrdt.sim.pedestrians import SocialForceCrowd
from xrdt.sim.scenario import load_scenario

# Where a walk ends: the first frame within this distance (m) of the person's last goal. From
# there on a person is arriving, not walking: they stop dead at 0.3 m (`SocialForceCrowd`), or,
# where someone already stands on a goal next to theirs (`corridor`: goals 5 cm apart), jiggle in
# front of them until the simulation ends. 1 m is more than the 0.6 m between two people at rest
# on neighbouring goals. Kept in, those frames were over half of the corridor's windows and made
# its Σ_h 2.3x wider along track and 6x across at 4 s than walking alone does; an episode's
# encounters happen while people walk.
ARRIVAL_M = 1.0


def simulated_walks(
    scenario: str, trials: int, seed: int, dt: float = 0.1, arrival: float = ARRIVAL_M
) -> list[np.ndarray]:
    """Walks (T, 2) of every person in `trials` randomised runs of a scenario, without a robot,
    simulated with the social force model at 20 ms and sampled every dt; each ends before the
    person first comes within `arrival` m of their last goal (0: kept to the end)."""
    if not arrival >= 0:  # also NaN
        raise ValueError(f"arrival must be a distance >= 0 m, got {arrival}")
    spec = load_scenario(scenario)
    walks = []
    for k in range(trials):
        trial = spec.sample(seed + k)
        crowd = SocialForceCrowd(trial.walkers, trial.world)
        sub = round(dt / 0.02)
        goals = np.array([w.waypoints[-1] for w in trial.walkers], dtype=np.float64)
        arrived = np.zeros(len(goals), dtype=bool)
        frames = []
        for _ in range(round(spec.max_time / dt)):
            frames.append(crowd.pos.copy())
            arrived |= np.linalg.norm(crowd.pos - goals, axis=1) < arrival
            # Every walk has ended (below), or everyone is at rest, when nobody's forces change
            # and no later frame moves by the 1e-3 m the cut below counts.
            if arrived.all() or (crowd.done.all() and np.abs(crowd.vel).max() < 1e-5):
                break
            for _ in range(sub):
                crowd.step(dt / sub)
        arr = np.stack(frames, axis=1)  # (H, T, 2)
        for h in range(len(goals)):
            walk = arr[h]
            near = np.linalg.norm(walk - goals[h], axis=1) < arrival
            if near.any():
                walk = walk[: int(np.argmax(near))]
            moving = np.linalg.norm(np.diff(walk, axis=0), axis=1) > 1e-3
            if moving.sum() > 60:
                walks.append(walk[: np.nonzero(moving)[0][-1] + 1])
    return walks


@lru_cache(maxsize=8)
def kalman_residual_covariance(
    scenario: str = "corridor",
    horizon: int = 40,
    dt: float = 0.1,
    trials: int = 20,
    seed: int = 10_000,
) -> np.ndarray:
    """(horizon, 2, 2) walking-frame Σ_h(t) of the CV Kalman filter on simulated walks of
    `scenario` (seeds disjoint from the benchmark's trials). Kept on disk between processes
    (`xrdt.diskcache`), keyed on the scenario's content, the arguments and the source."""

    def measure() -> np.ndarray:
        walks = simulated_walks(scenario, trials, seed, dt)
        cov, _ = measure_residual_covariance(walks, KalmanPredictor, horizon, dt)
        return cov

    args = {
        "scenario": load_scenario(scenario).model_dump(mode="json"),
        "horizon": horizon,
        "dt": dt,
        "trials": trials,
        "seed": seed,
    }
    cov = cached_array(
        "kalman-sigma-h",
        args,
        measure,
        valid=lambda a: a.shape == (horizon, 2, 2) and bool(np.isfinite(a).all()),
    )
    return cov
