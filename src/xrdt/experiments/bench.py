"""The closed-loop benchmark behind `xrdt bench` (the paper's Table II in simulation).

Every method runs the same seeded trials (scenario randomisation, actuation and observation noise
drawn from the trial seed). Methods and their predictors:

| method       | planner                        | predictor                                        |
|--------------|--------------------------------|--------------------------------------------------|
| sh-mpc       | SHMPC (CasADi + IPOPT)         | constant-velocity Kalman filter, its own Σ(t)    |
| vanilla      | VanillaMPPI                    | Kalman filter mean                               |
| dra-mppi     | DRAMPPI                        | Kalman filter, its own Σ(t)                      |
| ha-mppi      | HAMPPI, people plan-unaware    | Kalman mean + Σ_h(t) measured on simulated walks |
| ha-mppi-xr   | HAMPPI, people plan-aware      | the same                                         |

(The paper gives the baselines a Kalman filter with constant-velocity predictions; HA-MPPI uses
ATLAS. HA-MPPI's predictor is a name of `experiments.predictors.LIVE_PREDICTORS`:
`predictor="atlas"` with a trained run gives it an `ATLASPredictor` fed by each pedestrian's
simulated headset (`sim/sensing.py`); the default `kf` gives it the Kalman mean with the residual
covariance of that predictor, measured on simulated walks of the same scenario with seeds
disjoint from the trials.) All MPPI planners share MPPIConfig's costs (and the experiment's
`planner` settings) and the Husky limits; SH-MPC uses the same goal and control cost parameters
and limits. DRA-MPPI runs with its authors' K = 400 and, for this CPU's budget, 4000 Monte Carlo
points per step instead of 20 000.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from xrdt.catalog import BENCH_METHODS as _BENCH_METHODS
from xrdt.experiments.config import EpisodeConfig, merged
from xrdt.experiments.executors import Executor, LocalExecutor


class PlannerFactory(Protocol):
    """(world, seed, K, MPPI settings, robot preset name) -> planner."""

    def __call__(
        self,
        world: Any,
        seed: int,
        samples: int,
        settings: dict[str, Any] | None = None,
        robot: str = "husky",
    ) -> Any: ...


def _robot(name: str) -> Any:
    from xrdt.robot import ROBOTS, Unicycle

    return Unicycle(ROBOTS.get(name))


@dataclass(frozen=True)
class Method:
    """A benchmark condition: a planner factory (world, seed, samples, MPPI settings) -> planner,
    whether the people see its plan (w/ XR-DT), and whether it gets HA-MPPI's predictor (the
    experiment's live predictor; otherwise the Kalman filter with its own covariance, as the
    paper's baselines)."""

    label: str
    planner: PlannerFactory
    plan_aware: bool = False
    human_aware: bool = False


def _sh_mpc(
    world: Any,
    seed: int,
    samples: int,
    settings: dict[str, Any] | None = None,
    robot: str = "husky",
) -> Any:
    from xrdt.planning.shmpc import SHMPC

    # Its own config: the MPPI settings do not apply.
    return SHMPC(world=world, seed=seed, robot=_robot(robot))


def _mppi(name: str, **cfg: Any) -> PlannerFactory:
    def make(
        world: Any,
        seed: int,
        samples: int,
        settings: dict[str, Any] | None = None,
        robot: str = "husky",
    ) -> Any:
        from xrdt.planning import PLANNERS, MPPIConfig

        base = merged(settings or {}, {"num_samples": samples})
        c = MPPIConfig.model_validate(merged(base, cfg))
        return PLANNERS.get(name)(c, world=world, seed=seed, robot=_robot(robot))

    return make


# The methods; `xrdt.catalog.BENCH_METHODS` names them (and says what each is).
SH_MPC = Method("SH-MPC", _sh_mpc)
VANILLA = Method("Vanilla MPPI", _mppi("vanilla"))
# DRA-MPPI with its authors' K = 400 and, for this CPU's budget, 4000 points per step.
DRA_MPPI = Method("DRA-MPPI", _mppi("dra-mppi", num_samples=400, risk={"density_samples": 4000}))
HA_MPPI = Method("HA-MPPI w/o XR-DT", _mppi("ha-mppi"), human_aware=True)
HA_MPPI_XR = Method("HA-MPPI w/ XR-DT", _mppi("ha-mppi"), plan_aware=True, human_aware=True)
BENCH_METHODS = _BENCH_METHODS
METHODS = tuple(BENCH_METHODS.names())
LABELS = {n: BENCH_METHODS.get(n).label for n in METHODS}
PAPER_METRICS = (
    ("robot_duration_s", "Robot duration (s)"),
    ("robot_speed_mps", "Robot speed (m/s)"),
    ("human_duration_s", "Human duration (s)"),
    ("human_speed_mps", "Human speed (m/s)"),
    ("min_distance_m", "Min distance (m)"),
)


@dataclass(frozen=True)
class Job:
    method: str
    scenario: str
    peds: int
    seed: int
    human_model: str = "social_force"
    samples: int = 1024
    keep_trajectory: bool = False
    predictor: str = "kf"  # HA-MPPI's predictor, a name of LIVE_PREDICTORS
    atlas_run: str | None = None
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    planner: dict[str, Any] = field(default_factory=dict)  # MPPIConfig settings of every MPPI
    robot: str = "husky"  # a name of robot.ROBOTS
    record: tuple[str, ...] = ()  # extra records: "calibration" (experiments/calibration.py)
    # (along, cross) variance factors per horizon step on HA-MPPI's predicted covariance
    cov_scale: tuple[tuple[float, float], ...] | None = None


def run_job(job: Job) -> dict[str, Any]:
    """One closed-loop trial; returns a row of metrics (and the trajectories if asked)."""
    import torch

    torch.set_num_threads(1)
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup, baseline_predictor
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario

    method = BENCH_METHODS.get(job.method)
    episode = job.episode
    spec = load_scenario(job.scenario)
    trial = spec.sample(job.seed, job.peds, plan_aware=method.plan_aware)
    crowd = CROWDS.get(job.human_model)(trial.walkers, trial.world)
    live = LIVE_PREDICTORS.get(job.predictor)
    if method.human_aware:
        setup = LiveSetup(job.scenario, trial, job.seed, job.atlas_run)
        predictor, sensors = live.build(setup)
        if job.cov_scale is not None:
            from xrdt.prediction.residuals import ScaledCovariance

            predictor = ScaledCovariance(predictor, np.asarray(job.cov_scale))
    else:
        predictor, sensors = baseline_predictor(), None
    planner = method.planner(trial.world, job.seed, job.samples, job.planner, job.robot)
    t0 = time.perf_counter()
    calibration = "calibration" in job.record
    res = episode.run(
        planner, trial, crowd, predictor, job.seed, sensors=sensors, record_plans=calibration
    )
    goals = np.array([w.waypoints[-1] for w in trial.walkers]).reshape(-1, 2)
    row: dict[str, Any] = {
        "method": job.method,
        "scenario": job.scenario,
        "peds": job.peds,
        "seed": job.seed,
        "human_model": job.human_model,
        "predictor": job.predictor if method.human_aware else "kf",
        "robot": job.robot,
        **res.metrics(goals),
        "wall_s": time.perf_counter() - t0,
    }
    if calibration:
        from xrdt.experiments.calibration import episode_calibration

        row["calibration"] = episode_calibration(res, planner)
    if job.keep_trajectory:
        row["trajectory"] = {
            "times": res.times.tolist(),
            "robot": res.robot.tolist(),
            "people": res.people.tolist(),
        }
    return row


def run_jobs(
    jobs: Sequence[Job],
    executor: Executor | int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Every job's row, in the order of `jobs`. `executor`: an `experiments.executors` executor,
    or a count of local processes (0: one per core; 1: in this process)."""
    ex = LocalExecutor(executor) if isinstance(executor, int) else executor
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    for done, (i, row) in enumerate(ex.map(run_job, jobs), start=1):
        rows[i] = row
        if progress:
            progress(done, len(jobs))
    return [r for r in rows if r is not None]


# --------------------------------------------------------------------------- statistics
def _stats(values: np.ndarray) -> tuple[float, float, float, int]:
    """mean, std, 95% CI half-width (Student t), count of finite values."""
    from scipy import stats

    v = values[np.isfinite(values)]
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m, s = float(v.mean()), float(v.std(ddof=1)) if n > 1 else 0.0
    hw = float(stats.t.ppf(0.975, n - 1) * s / math.sqrt(n)) if n > 1 else float("nan")
    return m, s, hw, n


# The robot's time metrics mean something only for trials it finished: averaged over
# collisions and timeouts too, a planner that crashes early would look fast.
SUCCESS_ONLY = ("robot_duration_s", "robot_speed_mps", "spl")


def reference_method(rows: list[dict[str, Any]], preferred: str = "ha-mppi-xr") -> str | None:
    """The method p-values compare against: `preferred` if it ran, else the last that ran in
    METHODS order (None for no rows)."""
    ran = [m for m in METHODS if any(r["method"] == m for r in rows)]
    if not ran:
        return None
    return preferred if preferred in ran else ran[-1]


def summarise(rows: list[dict[str, Any]], reference: str | None = None) -> dict[str, Any]:
    """Per (peds, method): mean/std/CI of the paper's metrics and outcome rates, and Welch's
    t-test p-value of each metric against `reference` (default: `reference_method`). The robot's
    time metrics (SUCCESS_ONLY) are over successful trials only; `n` says how many."""
    from scipy import stats

    reference = reference or reference_method(rows)
    out: dict[str, Any] = {}
    for peds in sorted({r["peds"] for r in rows}):
        block: dict[str, Any] = {}
        ref_all = [r for r in rows if r["peds"] == peds and r["method"] == reference]
        for method in [m for m in METHODS if any(r["method"] == m for r in rows)]:
            sel = [r for r in rows if r["peds"] == peds and r["method"] == method]
            entry: dict[str, Any] = {"trials": len(sel), "reference": reference}
            for key in ("success", "collision", "timeout"):
                entry[f"{key}_rate"] = (
                    float(np.mean([r[key] for r in sel])) if sel else float("nan")
                )
            entry["successes"] = int(sum(bool(r["success"]) for r in sel))
            for key, _ in (
                *PAPER_METRICS,
                ("min_clearance_m", ""),
                ("spl", ""),
                ("path_irregularity_rad", ""),
                ("jerk_mps3", ""),
                ("min_ttc_s", ""),
                ("intrusion_1.2_share", ""),
            ):
                only = key in SUCCESS_ONLY
                use = [r for r in sel if r["success"]] if only else sel
                ref = [r for r in ref_all if r["success"]] if only else ref_all
                vals = np.array([r[key] for r in use], dtype=float)
                m, s, hw, n = _stats(vals)
                p = float("nan")
                if ref and method != reference:
                    a = np.array([r[key] for r in ref], dtype=float)
                    a, b = a[np.isfinite(a)], vals[np.isfinite(vals)]
                    scale = max(
                        abs(a.mean()) if len(a) else 0.0, abs(b.mean()) if len(b) else 0.0, 1e-12
                    )
                    spread = max(a.std() if len(a) else 0.0, b.std() if len(b) else 0.0)
                    # Welch's test is meaningless (and numerically unstable) for constant samples.
                    if len(a) > 1 and len(b) > 1 and spread > 1e-6 * scale:
                        with warnings.catch_warnings():
                            # One constant group (the other varies) is a well-defined Welch
                            # test; scipy still warns about that group's moment.
                            warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
                            p = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
                entry[key] = {
                    "mean": m,
                    "std": s,
                    "ci95": hw,
                    "n": n,
                    "p_vs_ref": p,
                    "successful_trials_only": only,
                }
            block[method] = entry
        out[str(peds)] = block
    return out


def _cell(c: dict[str, Any], spread: str = "std") -> str:
    if c["n"] == 0:
        return "–"
    return f"{c['mean']:.2f} ± {c[spread]:.2f}"


def table_markdown(summary: dict[str, Any]) -> str:
    """Table II layout: mean ± std per metric; then CI, outcomes and p-values against the
    reference method recorded in the summary."""
    first = next((e for block in summary.values() for e in block.values()), None)
    reference = first["reference"] if first else None
    only = ", ".join(lab for k, lab in PAPER_METRICS if k in SUCCESS_ONLY)
    head = "| # peds | Method | successes | " + " | ".join(lab for _, lab in PAPER_METRICS) + " |"
    lines = [
        f"{only}: over successful trials only (their count in 'successes'); the other metrics "
        "over all trials.",
        "",
        head,
        "|---|---|---|" + "---|" * len(PAPER_METRICS),
    ]
    for peds, block in summary.items():
        for method, e in block.items():
            cells = [_cell(e[k]) for k, _ in PAPER_METRICS]
            lines.append(
                f"| {peds} | {LABELS[method]} | {e['successes']}/{e['trials']} | "
                + " | ".join(cells)
                + " |"
            )
    lines += [
        "",
        "95% confidence intervals (mean ± half-width), outcome rates and Welch's t-test "
        f"p-values against {LABELS.get(str(reference), reference)} (the reference method of "
        "this run):",
        "",
    ]
    lines.append(
        "| # peds | Method | success / collision / timeout | "
        + " | ".join(lab for _, lab in PAPER_METRICS)
        + " |"
    )
    lines.append("|---|---|---|" + "---|" * len(PAPER_METRICS))
    for peds, block in summary.items():
        for method, e in block.items():
            out = f"{e['success_rate']:.2f} / {e['collision_rate']:.2f} / {e['timeout_rate']:.2f}"
            cells = []
            for k, _ in PAPER_METRICS:
                c = e[k]
                p = "" if not np.isfinite(c["p_vs_ref"]) else f" (p={c['p_vs_ref']:.3f})"
                cells.append(f"{_cell(c, 'ci95')}{p}")
            lines.append(f"| {peds} | {LABELS[method]} | {out} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_results(out: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: v for k, v in r.items() if k != "trajectory"} for r in rows]
    summary = summarise(clean)
    (out / "results.json").write_text(
        json.dumps({"meta": meta, "trials": clean, "summary": summary}, indent=1, default=float)
    )
    md = table_markdown(summary)
    if str(meta.get("predictor", "")).startswith("atlas"):
        which = "offline" if meta["predictor"] == "atlas-offline" else "closed-loop when measured"
        md = (
            f"HA-MPPI rows: ATLAS predictor (run `{meta.get('atlas_run') or 'the pretrained one'}`"
            ", fed by simulated "
            f"headsets; Σ_h(t): {which}); baselines: Kalman filter.\n\n" + md
        )
    (out / "table.md").write_text(md)
    return summary
