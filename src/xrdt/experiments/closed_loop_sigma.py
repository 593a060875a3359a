"""Σ_h(t) of an ATLAS run measured where the planner uses it (`xrdt sigma --run RUN`).

The validation split's Σ_h(t) (RUN/residuals.json) is the error of the model on recorded
sessions. In closed loop the people react to a robot the planner drives with that very model, so
the errors differ. Here HA-MPPI drives with the run (every pedestrian wearing a simulated
headset, as in `xrdt bench --predictor atlas`) through `trials` trials per crowd size on seeds
disjoint from the bench's (the bench's trials are seeds 0..trials-1; these start at 20 000);
every planner step's prediction of every person is compared with where they then walked, in
the walking frame of that prediction (x from the person's last observed position towards the
last predicted one: the frame `ATLASPredictor` then rotates Σ_h(t) from; the same residuals in
the last pose's heading frame, the frame of earlier runs, are kept beside it under "heading" for
comparison). Σ_h(t) is the second moment E[e eᵀ] per horizon step over every prediction with
that step inside the episode and before the person arrives (within `sim.walks.ARRIVAL_M` of
their last goal: the rule of the Kalman filter's Σ_h(t), `sim.walks`; arrivals are counted
separately, `arrival_sigma_h`), written to RUN/residuals_closed_loop.json, which
`ATLASPredictor` (and so `xrdt bench` and `xrdt serve`) uses by default from then on.

Why arrivals are left out: the bench's people walk to the corridor's end and stand there while
the robot finishes; a model trained on sessions that end when the wearer arrives has never seen
anyone stop, and keeps them walking (2-4 m of error at 4 s). Those frames were most of the large
errors, are not where the robot meets people, and were left out of the Kalman filter's Σ_h(t)
for the same reason.

The drive uses the run's offline Σ_h(t): the closed-loop one depends on how the robot drove,
and one measurement is the first step of a fixed point that is not iterated (a second pass,
driving with the closed-loop Σ_h(t), has not been tried).

The same measurement for the Kalman filter (`predictor="kf"`, `xrdt sigma --predictor kf`):
HA-MPPI drives with the Kalman mean and its Σ_h(t) from walks without a robot (`--predictor
kf`), the residuals are taken the same way (the walking frame of each prediction; "heading"
is the filter's velocity direction), and `kalman_closed_loop_sigma` keeps the result on disk
for `xrdt bench --predictor kf-closed-loop`: the Kalman filter with a spread measured where the
planner uses it, as `atlas` has, for a like-for-like comparison of the two means.
"""

from __future__ import annotations

import inspect
import json
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.data.features import to_heading_frame, walking_yaws
from xrdt.diskcache import cached_array
from xrdt.experiments.config import EpisodeConfig
from xrdt.sim.walks import ARRIVAL_M

SEED = 20_000  # first trial seed: disjoint from the bench's 0..trials-1
PREDICTORS = ("atlas", "kf")  # what `measure` can drive with
KF_HORIZON, KF_DT = 40, 0.1  # the Kalman filter's Σ_h(t): the planner's 4 s at 10 Hz


@dataclass(frozen=True)
class SigmaJob:
    run: str | None  # the ATLAS run; None for the Kalman filter
    predictor: str
    scenario: str
    peds: int
    seed: int
    method: str
    samples: int
    sigma: str


def _episode(job: SigmaJob) -> dict[str, Any]:
    """One closed-loop trial: the sums of e eᵀ per horizon step, their counts, the outcome."""
    import torch

    torch.set_num_threads(1)
    from xrdt.experiments.bench import BENCH_METHODS
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.prediction.atlas.predictor import ATLASPredictor
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario
    from xrdt.sim.sensing import EgocentricRig

    method = BENCH_METHODS.get(job.method)
    trial = load_scenario(job.scenario).sample(job.seed, job.peds, plan_aware=method.plan_aware)
    crowd = CROWDS.get("social_force")(trial.walkers, trial.world)
    predictor: Any
    sensors: Any
    if job.run is not None:  # ATLAS
        atlas = ATLASPredictor.load(job.run, sigma=job.sigma)
        predictor, last_poses, N = atlas, atlas.last_poses, atlas.cfg.pred
        sensors = EgocentricRig(trial.world, seed=job.seed).observe
    else:  # the bench's `kf`: the Kalman mean with Σ_h(t) from walks without a robot
        setup = LiveSetup(job.scenario, trial, job.seed)
        predictor, sensors = LIVE_PREDICTORS.get("kf").build(setup)
        last_poses, N = (lambda: _kalman_poses(predictor)), KF_HORIZON
    planner = method.planner(trial.world, job.seed, job.samples, None, "husky")
    records: list[tuple[int, list[int], np.ndarray, np.ndarray]] = []  # step, ids, mean, yaws
    inner = predictor.predict
    step = [0]

    def predict(horizon: int, dt: float) -> Any:
        pred = inner(horizon, dt)
        poses = last_poses()
        ids = predictor.track_ids()
        mean = np.asarray(pred.mean, dtype=np.float64)[..., :2]
        here = np.array([poses[t][:2] for t in ids]).reshape(len(ids), 2)
        heading = np.array([poses[t][2] for t in ids])
        yaws = np.stack([walking_yaws(mean, here, heading), heading], -1)  # (H, [walking, heading])
        records.append((step[0], ids, mean, yaws))
        step[0] += 1
        return pred

    predictor.predict = predict
    res = EpisodeConfig().run(planner, trial, crowd, predictor, job.seed, sensors=sensors)
    # sums[f, a]: frame f (walking, heading), a: person walking (0) or arrived (1)
    sums, counts = np.zeros((2, 2, N, 2, 2)), np.zeros((2, N), int)
    people = res.people  # (T, H, 2): people[i] at the time of planner step i
    goals = np.array([w.waypoints[-1] for w in trial.walkers], dtype=np.float64)
    near = np.linalg.norm(people - goals[None], axis=-1) < ARRIVAL_M  # (T, H)
    arrived = np.maximum.accumulate(near, axis=0)
    for i, ids, mean, yaws in records:
        for h, tid in enumerate(ids):
            k = min(mean.shape[1], len(people) - 1 - i)  # steps inside the episode
            if k <= 0:
                continue
            world = people[i + 1 : i + 1 + k, tid] - mean[h, :k]  # (k, 2) world frame
            late = arrived[i + 1 : i + 1 + k, tid]  # the person has arrived by that step
            for f in (0, 1):
                e = to_heading_frame(world, yaws[h, f])  # Rᵀ e, as rows
                ee = np.einsum("ti,tj->tij", e, e)
                for a in (0, 1):
                    m = late == bool(a)
                    sums[f, a, :k][m] += ee[m]
                    if f == 0:
                        counts[a, :k][m] += 1
    return {"sums": sums, "counts": counts, "outcome": res.outcome, "seed": job.seed}


def _kalman_poses(predictor: Any) -> dict[int, np.ndarray]:
    """(x, y, yaw) of each track of a `CalibratedPredictor` over the Kalman filter: its last
    observed position and the filter's velocity direction (the "heading" frame)."""
    here = predictor.last_positions()
    out = {}
    for tid, kf in predictor.base.tracks.items():
        vx, vy = kf.x[:, 1]
        out[tid] = np.array([*here[tid][:2], np.arctan2(vy, vx)])
    return out


def measure(
    run: str | Path | None,
    *,
    scenario: str = "corridor",
    peds: Sequence[int] = (1, 2),
    trials: int = 10,
    seed: int = SEED,
    method: str = "ha-mppi",
    samples: int = 1024,
    sigma: str = "offline",
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    predictor: str = "atlas",
) -> dict[str, Any]:
    """Measure the closed-loop Σ_h(t) of an ATLAS run (`predictor="atlas"`) or of the Kalman
    filter (`"kf"`, `run` None; see the module docstring); returns the payload of
    RUN/residuals_closed_loop.json (not written here: `write`)."""
    from xrdt.experiments.bench import BENCH_METHODS
    from xrdt.prediction.atlas.run import FRAMES, load_run

    if predictor not in PREDICTORS:
        raise ValueError(f"predictor must be one of {', '.join(PREDICTORS)}, got {predictor!r}")
    if predictor == "atlas":
        if run is None:
            raise ValueError("predictor 'atlas' needs a run")
        dt = load_run(run).config.model.dt  # a damaged run fails before any episode
    elif run is not None:
        raise ValueError("predictor 'kf' takes no run (the Kalman filter is not trained)")
    else:
        dt = KF_DT
    BENCH_METHODS.check(method)
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not peds or min(peds) < 1:
        raise ValueError(f"peds must list crowd sizes >= 1, got {list(peds)}")
    name = None if run is None else str(run)
    jobs = [
        SigmaJob(name, predictor, scenario, n, seed + k, method, samples, sigma)
        for n in peds
        for k in range(trials)
    ]
    t0 = time.perf_counter()
    results = []
    if workers == 1:
        for j in jobs:
            results.append(_episode(j))
            if progress is not None:
                progress(len(results), len(jobs))
    else:
        with ProcessPoolExecutor(workers) as pool:
            for out in pool.map(_episode, jobs):
                results.append(out)
                if progress is not None:
                    progress(len(results), len(jobs))
    sums = np.sum([x["sums"] for x in results], axis=0)
    counts = np.sum([x["counts"] for x in results], axis=0)
    if counts[0].min() == 0:
        raise ValueError("no prediction of a walking person reached the end of the horizon")

    def moments(s: np.ndarray) -> dict[str, Any]:  # s: (2 [walking, arrived], N, 2, 2)
        return {
            "sigma_h": (s[0] / counts[0][:, None, None]).tolist(),
            "arrival_sigma_h": (s[1] / np.maximum(counts[1], 1)[:, None, None]).tolist(),
            "all_sigma_h": (s.sum(0) / counts.sum(0)[:, None, None]).tolist(),
        }

    return {
        **moments(sums[0]),
        "windows_per_step": counts[0].tolist(),
        "arrival_windows_per_step": counts[1].tolist(),
        "arrival_m": ARRIVAL_M,
        "dt": dt,
        "frame": FRAMES["walking"],
        "heading": {**moments(sums[1]), "frame": FRAMES["heading"]},
        "measured_with": _measured_with(
            predictor, scenario, peds, trials, seed, method, samples, sigma
        ),
        "outcomes": {
            o: sum(x["outcome"] == o for x in results) for o in ("goal", "collision", "timeout")
        },
        "wall_s": time.perf_counter() - t0,
    }


def _measured_with(
    predictor: str,
    scenario: str,
    peds: Sequence[int],
    trials: int,
    seed: int,
    method: str,
    samples: int,
    sigma: str,
) -> dict[str, Any]:
    # ATLAS's payload keeps the keys of the runs written before the Kalman filter's existed
    return {
        **({} if predictor == "atlas" else {"predictor": predictor}),
        "scenario": scenario,
        "peds": list(peds),
        "trials": trials,
        "seeds": [seed, seed + trials - 1],
        "method": method,
        "samples": samples,
        "sigma_driven": sigma if predictor == "atlas" else "walks without a robot",
        "crowd": "social_force",
    }


def is_kalman_default(payload: dict[str, Any], scenario: str) -> bool:
    """Whether `payload` is the Kalman filter's, measured on `scenario` with `measure`'s
    defaults (what `kalman_closed_loop_sigma` stores)."""
    d = {k: v.default for k, v in inspect.signature(measure).parameters.items()}
    args = {k: d[k] for k in ("peds", "trials", "seed", "method", "samples", "sigma")}
    return payload.get("measured_with") == _measured_with("kf", scenario, **args)


def kalman_closed_loop_sigma(
    scenario: str = "corridor", *, workers: int = 1, measured: dict[str, Any] | None = None
) -> np.ndarray:
    """(40, 2, 2) walking-frame Σ_h(t) of the Kalman filter measured in closed loop with the
    defaults of `measure` (1 and 2 people, 10 trials each from seed 20 000, HA-MPPI K = 1024):
    the spread of `--predictor kf-closed-loop`. Kept on disk (`xrdt.diskcache`, keyed on the
    scenario's content and the package source): the first use measures it (20 trials, a minute
    or two), later ones read it. `measured`: a payload of `measure(None, predictor="kf",
    scenario=scenario)` with those defaults, stored instead of measuring again (`xrdt sigma
    --predictor kf` passes its own)."""
    from xrdt.sim.scenario import load_scenario

    if measured is not None and not is_kalman_default(measured, scenario):
        raise ValueError(
            "only a Kalman payload measured with measure()'s defaults can be stored as "
            f"kf-closed-loop's Σ_h(t); this one was {measured.get('measured_with')}"
        )

    def compute() -> np.ndarray:
        payload = measured or measure(None, predictor="kf", scenario=scenario, workers=workers)
        return np.asarray(payload["sigma_h"], dtype=np.float64)

    args = {"scenario": load_scenario(scenario).model_dump(mode="json")}
    return cached_array(
        "kalman-closed-loop-sigma-h",
        args,
        compute,
        valid=lambda a: a.shape == (KF_HORIZON, 2, 2) and bool(np.isfinite(a).all()),
    )


def write(run: str | Path, payload: dict[str, Any]) -> Path:
    """RUN/residuals_closed_loop.json (atomically)."""
    from xrdt.prediction.atlas.run import CLOSED_LOOP_FILE

    path = Path(run) / CLOSED_LOOP_FILE
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    tmp.replace(path)
    return path


def per_second(sigma: np.ndarray, dt: float) -> dict[str, tuple[float, float]]:
    """(along, across) standard deviations (m) at each whole second of the horizon."""
    out = {}
    for k in range(len(sigma)):
        t = (k + 1) * dt
        if abs(t - round(t)) < 1e-6:
            out[f"{round(t)}s"] = (float(np.sqrt(sigma[k, 0, 0])), float(np.sqrt(sigma[k, 1, 1])))
    return out
