"""The default end-to-end run behind `xrdt demo` and `make demo`.

The paper's corridor scenario (2.5 m wide, two people walking towards the robot, keeping to their
side) with HA-MPPI and plan-aware people (the "w/ XR-DT" condition: they see the robot's plan).
People follow the social force model with time-to-collision anticipation; a constant-velocity
Kalman filter tracks them and HA-MPPI uses its mean with the residual covariance Σ_h(t) measured on
simulated walks. Writes a figure, an animation and the metrics to the output folder.

A closed loop amplifies floating-point differences (reduction order differs by CPU and thread
count), so one run's numbers are an anecdote: `seeds` runs the same episode over that many seeds
(in parallel processes) and reports the median and range of each metric.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.experiments.config import EpisodeConfig
from xrdt.planning import PLANNERS, MPPIConfig
from xrdt.prediction import KalmanPredictor
from xrdt.prediction.residuals import CalibratedPredictor
from xrdt.sim.walks import kalman_residual_covariance
from xrdt.sim.episode import EpisodeResult
from xrdt.sim.pedestrians import SocialForceCrowd
from xrdt.sim.scenario import ScenarioSpec, Trial, load_scenario
from xrdt.viz.episode import plot_episode

DISTRIBUTION_METRICS = (
    "robot_duration_s",
    "robot_speed_mps",
    "human_duration_s",
    "min_distance_m",
    "min_clearance_m",
    "plan_ms_median",
)


def run_demo(
    out: str | Path = "out",
    *,
    method: str = "ha-mppi",
    seed: int = 0,
    samples: int = 1024,
    device: str = "cpu",
    scenario: str = "corridor",
    peds: int = 2,
    plan_aware: bool = True,
    animate: bool = True,
    seeds: int = 1,
    workers: int = 0,
) -> tuple[EpisodeResult, dict[str, object]]:
    """Run the demo episode; write `demo.png`, `demo.gif` and `demo.json` to `out`. With
    `seeds` > 1 the episode also runs with seeds seed+1 .. seed+seeds−1 (on `workers`
    processes, 0: one per core) and summary["distribution"] holds, per metric, the median, min,
    max and values over all seeds, and the outcome counts."""
    PLANNERS.check(method)
    if seeds < 1:
        raise ValueError(f"seeds must be at least 1, got {seeds}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kw: dict[str, Any] = dict(
        method=method,
        samples=samples,
        device=device,
        scenario=scenario,
        peds=peds,
        plan_aware=plan_aware,
    )
    result, trial, _ = _episode(seed, snapshots=True, **kw)
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    aware = "plan-aware" if plan_aware else "plan-unaware"
    title = f"{method}: {scenario}, {peds} {aware} people (seed {seed})"
    figure = plot_episode(result, out / "demo.png", title=title)
    summary: dict[str, object] = {
        "method": method,
        "scenario": scenario,
        "peds": peds,
        "plan_aware": plan_aware,
        "seed": seed,
        "samples": samples,
        **result.metrics(goals),
        "figure": str(figure),
    }
    if animate:
        from xrdt.viz.episode import animation

        traj = {"times": result.times, "robot": result.robot, "people": result.people}
        summary["animation"] = str(animation(traj, trial.world, out / "demo.gif", title))
    if seeds > 1:
        rows = [dict(result.metrics(goals), seed=seed)]
        rows += _more_seeds([seed + k for k in range(1, seeds)], workers, kw)
        summary["distribution"] = distribution(rows)
    (out / "demo.json").write_text(json.dumps(summary, indent=2, default=float))
    return result, summary


def distribution(rows: list[dict]) -> dict[str, object]:
    """Median, range and values of each metric over per-seed rows, and the outcome counts."""
    dist: dict[str, object] = {"seeds": [int(r["seed"]) for r in rows]}
    for key in DISTRIBUTION_METRICS:
        v = np.array([float(r[key]) for r in rows])
        dist[key] = {
            "median": float(np.median(v)),
            "min": float(v.min()),
            "max": float(v.max()),
            "values": v.tolist(),
        }
    outcomes = [str(r["outcome"]) for r in rows]
    dist["outcomes"] = {o: outcomes.count(o) for o in sorted(set(outcomes))}
    return dist


def _seed_metrics(seed: int, kw: dict) -> dict:
    import torch

    torch.set_num_threads(1)  # one process per core
    result, trial, _ = _episode(seed, snapshots=False, **kw)
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    return dict(result.metrics(goals), seed=seed)


def _more_seeds(seeds: list[int], workers: int, kw: dict) -> list[dict]:
    import os
    from concurrent.futures import ProcessPoolExecutor

    workers = workers or max(1, os.cpu_count() or 1)
    if workers == 1:
        return [_seed_metrics(s, kw) for s in seeds]
    with ProcessPoolExecutor(max_workers=min(workers, len(seeds))) as ex:
        return list(ex.map(_seed_metrics, seeds, [kw] * len(seeds)))


def _episode(
    seed: int,
    *,
    method: str,
    samples: int,
    device: str,
    scenario: str,
    peds: int,
    plan_aware: bool,
    snapshots: bool,
) -> tuple[EpisodeResult, Trial, ScenarioSpec]:
    """One demo episode (the same set-up for the figure run and the seed sweep)."""
    episode = EpisodeConfig()  # the benchmark's physics and noise
    spec = load_scenario(scenario)
    trial = spec.sample(seed, peds, plan_aware=plan_aware)
    planner = PLANNERS.get(method)(
        MPPIConfig(num_samples=samples), world=trial.world, seed=seed, device=device
    )
    predictor = CalibratedPredictor(KalmanPredictor(), kalman_residual_covariance(scenario))
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    snaps = (0.0, 3.0, 5.0, 7.0, 10.0) if snapshots else ()
    result = episode.run(planner, trial, crowd, predictor, seed, snapshot_times=snaps)
    return result, trial, spec
