"""The default end-to-end run behind `xrdt demo` and `make demo`.

The paper's corridor scenario (2.5 m wide, two people walking towards the robot, keeping to their
side) with HA-MPPI and plan-aware people (the "w/ XR-DT" condition: they see the robot's plan).
People follow the social force model with time-to-collision anticipation; a constant-velocity
Kalman filter tracks them and HA-MPPI uses its mean with the residual covariance Σ_h(t) measured on
simulated walks. Writes a figure, an animation and the metrics to the output folder. Every
setting is a field of `experiments.config.DemoConfig` (`xrdt demo --config FILE`, e.g.
`configs/demo.yaml`).

A closed loop amplifies floating-point differences (reduction order differs by CPU and thread
count), so one run's numbers are an anecdote: `seeds` runs the same episode over that many seeds
(in parallel processes) and reports the median and range of each metric.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from xrdt.experiments.config import DemoConfig
from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
from xrdt.planning import PLANNERS
from xrdt.robot import ROBOTS, Unicycle
from xrdt.sim.crowds import CROWDS
from xrdt.sim.episode import EpisodeResult
from xrdt.sim.scenario import Trial, load_scenario
from xrdt.viz.episode import plot_episode

DISTRIBUTION_METRICS = (
    "robot_duration_s",
    "robot_speed_mps",
    "human_duration_s",
    "min_distance_m",
    "min_clearance_m",
    "waiting_turn_rad",
    "waiting_sweep_rad",
    "plan_ms_median",
)


def run_demo(
    out: str | Path = "out", config: DemoConfig | None = None, *, workers: int = 0
) -> tuple[EpisodeResult, dict[str, object]]:
    """Run the demo episode of `config` (default: `DemoConfig()`); write `demo.png`, `demo.gif`
    and `demo.json` to `out`. With `config.seeds` > 1 the episode also runs with seeds seed+1 ..
    seed+seeds−1 (on `workers` processes, 0: one per core) and summary["distribution"] holds,
    per metric, the median, min, max and values over all seeds, and the outcome counts."""
    cfg = config or DemoConfig()
    LIVE_PREDICTORS.get(cfg.predictor).check(cfg.atlas_run)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result, trial = _episode(cfg, cfg.seed, snapshots=True)
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    aware = "plan-aware" if cfg.plan_aware else "plan-unaware"
    title = f"{cfg.method}: {cfg.scenario}, {cfg.peds} {aware} people (seed {cfg.seed})"
    figure = plot_episode(result, out / "demo.png", title=title)
    summary: dict[str, object] = {
        "method": cfg.method,
        "scenario": cfg.scenario,
        "peds": cfg.peds,
        "plan_aware": cfg.plan_aware,
        "seed": cfg.seed,
        "samples": cfg.samples,
        "predictor": cfg.predictor,
        "human_model": cfg.human_model,
        "robot": cfg.robot,
        **result.metrics(goals),
        "figure": str(figure),
        "config": cfg.model_dump(mode="json"),
    }
    if cfg.animate:
        from xrdt.viz.episode import animation

        traj = {"times": result.times, "robot": result.robot, "people": result.people}
        summary["animation"] = str(animation(traj, trial.world, out / "demo.gif", title))
    if cfg.seeds > 1:
        rows = [dict(result.metrics(goals), seed=cfg.seed)]
        rows += _more_seeds(cfg, [cfg.seed + k for k in range(1, cfg.seeds)], workers)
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


def _seed_metrics(cfg: DemoConfig, seed: int) -> dict:
    import torch

    torch.set_num_threads(1)  # one process per core
    result, trial = _episode(cfg, seed, snapshots=False)
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    return dict(result.metrics(goals), seed=seed)


def _more_seeds(cfg: DemoConfig, seeds: list[int], workers: int) -> list[dict]:
    import os
    from concurrent.futures import ProcessPoolExecutor

    workers = workers or max(1, os.cpu_count() or 1)
    if workers == 1:
        return [_seed_metrics(cfg, s) for s in seeds]
    with ProcessPoolExecutor(max_workers=min(workers, len(seeds))) as ex:
        return list(ex.map(_seed_metrics, [cfg] * len(seeds), seeds))


def _episode(cfg: DemoConfig, seed: int, *, snapshots: bool) -> tuple[EpisodeResult, Trial]:
    """One demo episode (the same set-up for the figure run and the seed sweep)."""
    trial = load_scenario(cfg.scenario).sample(seed, cfg.peds, plan_aware=cfg.plan_aware)
    planner = PLANNERS.get(cfg.method)(
        cfg.mppi_config(),
        world=trial.world,
        seed=seed,
        device=cfg.device,
        robot=Unicycle(ROBOTS.get(cfg.robot)),
    )
    predictor, sensors = LIVE_PREDICTORS.get(cfg.predictor).build(
        LiveSetup(cfg.scenario, trial, seed, cfg.atlas_run)
    )
    crowd = CROWDS.get(cfg.human_model)(trial.walkers, trial.world)
    snaps = (0.0, 3.0, 5.0, 7.0, 10.0) if snapshots else ()
    result = cfg.episode.run(
        planner, trial, crowd, predictor, seed, sensors=sensors, snapshot_times=snaps
    )
    return result, trial
