"""Where a predictor costs the robot time in `xrdt bench`: the passing of each person.

For each seed, runs the bench's trial (corridor, HA-MPPI, social-force people; the same trial as
`xrdt bench --seed S`) once per predictor with every planner step's plan and prediction kept, and
looks at the steps where a person still walking passes the robot (their actual positions over the
plan's horizon come within `--near` m of the executed plan):

* the robot's commanded speed on those steps (m/s) and how many steps it drove below 0.6 m/s,
* that person's prediction error at the plan's end (4 s, m), beside the same error for the people
  walking but not passing and not arriving within the 4 s (a predictor can be good on the whole
  and poor where it matters),
* the predicted minus the actual clearance to the plan (m): negative when the predictor puts the
  person closer to the robot's path than they walk, and the share of steps where it does so by
  more than 0.2 m,
* the 4 s error across the person's own way (the line from where they are to where they are 4 s
  later), positive towards the side the robot is on: a bias there is a predictor that expects
  people to drift into the robot's way (or not to make room for it) more than they do.

With --shadow the Kalman filter drives every trial and each predictor, fed the same observations
and headsets, is scored off the loop on the Kalman filter's steps: whether a predictor's errors
come from the situations its own driving makes (closed-loop shift) or are its own.

Prints one row per predictor (means over the seeds' passing steps, the duration with its 95 %
interval over seeds) and writes passing.json with every seed's figures.

    python benchmarks/passing.py --out out/passing --seeds 0-29 [--predictors atlas kf] [--shadow]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script

console = Console()


def seeds_of(text: str) -> list[int]:
    """'0-29' or '3,7,9' → seeds (argparse type: a bad list is a usage error naming it)."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: seeds are 'A-B' or 'A,B,C' (integers)"
        ) from None
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}: no seed in it")
    return out


class Shadow:
    """The Kalman filter drives the planner; `shadow`, fed the same observations (and the
    headsets), predicts beside it off the loop and its predictions are kept, one per step."""

    def __init__(self, main: Any, shadow: Any) -> None:
        self.main, self.shadow = main, shadow
        self.kept: list[tuple[list[int], np.ndarray]] = []

    def observe(self, stamp: float, positions: Any, ego: Any = None) -> None:
        self.main.observe(stamp, positions)
        self.shadow.observe(stamp, positions, ego=ego)

    def predict(self, horizon: int, dt: float) -> Any:
        pred = self.shadow.predict(horizon, dt)
        mean = np.asarray(pred.mean, dtype=np.float64)[..., :2]
        self.kept.append((list(self.shadow.track_ids()), mean))
        return self.main.predict(horizon, dt)

    def track_ids(self) -> list[int]:
        return self.main.track_ids()


def trial(job: tuple[int, str, str | None, str, int, float, bool]) -> dict[str, Any]:
    """One bench trial: duration and the passing-step figures of one predictor (with `shadow`,
    of its predictions while the Kalman filter drives)."""
    import torch

    torch.set_num_threads(1)
    from xrdt.experiments.bench import BENCH_METHODS
    from xrdt.experiments.config import EpisodeConfig
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario
    from xrdt.sim.walks import ARRIVAL_M

    seed, pred, run, method_name, peds, near, shadow = job
    method = BENCH_METHODS.get(method_name)
    tr = load_scenario("corridor").sample(seed, peds, plan_aware=method.plan_aware)
    crowd = CROWDS.get("social_force")(tr.walkers, tr.world)
    setup = LiveSetup("corridor", tr, seed, run)
    predictor, sensors = LIVE_PREDICTORS.get(pred).build(setup)
    if shadow:
        predictor = Shadow(LIVE_PREDICTORS.get("kf").build(setup)[0], predictor)
    planner = method.planner(tr.world, seed, 1024, {}, "husky")
    res = EpisodeConfig().run(
        planner, tr, crowd, predictor, seed, sensors=sensors, record_plans=True
    )
    goals = np.array([w.waypoints[-1] for w in tr.walkers], dtype=np.float64)
    people = res.people  # (T, H, 2) at the planner's steps
    arrived = np.maximum.accumulate(np.linalg.norm(people - goals[None], axis=-1) < ARRIVAL_M, 0)
    speeds, errors, gaps, elsewhere, lateral = [], [], [], [], []
    kept = predictor.kept if shadow else [(p.track_ids, p.mean) for p in res.plans]
    for p, (track_ids, means) in zip(res.plans, kept, strict=True):
        i = p.step
        k = min(len(p.positions), len(people) - 1 - i)
        if k <= 0 or i >= len(res.controls):
            continue
        best = None
        for h, tid in enumerate(track_ids):
            if arrived[i, tid]:
                continue
            actual = people[i + 1 : i + 1 + k, tid]
            a_clr = float(np.linalg.norm(actual - p.positions[:k], axis=1).min())
            if a_clr >= near and k == len(p.positions) and not arrived[i + k, tid]:
                elsewhere.append(float(np.linalg.norm(means[h, k - 1] - actual[-1])))
            if a_clr < near and (best is None or a_clr < best[0]):
                p_clr = float(np.linalg.norm(means[h, :k] - p.positions[:k], axis=1).min())
                err = means[h, k - 1] - actual[-1]
                best = (a_clr, p_clr, float(np.linalg.norm(err)), err, people[i, tid], actual[-1])
        if best is not None:
            speeds.append(float(res.controls[i, 0]))
            gaps.append(best[1] - best[0])
            errors.append(best[2])
            # The error across the person's own way, signed towards the robot's side of it.
            way = best[5] - best[4]
            if np.linalg.norm(way) > 0.5:
                u = way / np.linalg.norm(way)
                left = np.array([-u[1], u[0]])
                side = 1.0 if np.dot(res.robot[i, :2] - best[4], left) >= 0 else -1.0
                lateral.append(float(np.dot(best[3], left)) * side)
    v = np.array(speeds)
    g = np.array(gaps)
    return {
        "seed": seed,
        "predictor": f"{pred} (shadow)" if shadow else pred,
        "outcome": res.outcome,
        "duration_s": res.duration,
        "passing_steps": len(v),
        "passing_speed_mps": float(v.mean()) if len(v) else float("nan"),
        "slow_steps": int((v < 0.6).sum()),
        "error_end_m": float(np.mean(errors)) if errors else float("nan"),
        "elsewhere_steps": len(elsewhere),
        "error_end_elsewhere_m": float(np.mean(elsewhere)) if elsewhere else float("nan"),
        "clearance_gap_m": float(g.mean()) if len(g) else float("nan"),
        "lateral_steps": len(lateral),
        "towards_robot_m": float(np.mean(lateral)) if lateral else float("nan"),
        "closer_share": float(np.mean(g < -0.2)) if len(g) else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/passing"))
    ap.add_argument("--seeds", type=seeds_of, default="0-29", help="'0-29' or '3,7,9'")
    ap.add_argument("--predictors", nargs="+", default=["atlas", "kf"])
    ap.add_argument("--atlas-run", default=None, help="ATLAS run (default: the pretrained one)")
    ap.add_argument("--method", default="ha-mppi")
    ap.add_argument("--peds", type=int, default=2)
    ap.add_argument("--near", type=float, default=2.0, help="passing: within this of the plan, m")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument(
        "--shadow",
        action="store_true",
        help="the Kalman filter drives; each predictor is scored off the loop, on the same steps",
    )
    args = ap.parse_args()
    if args.workers < 1 or args.peds < 1 or args.near <= 0:
        ap.error("--workers and --peds must be >= 1 and --near > 0")

    seeds = args.seeds
    jobs = [
        (s, p, args.atlas_run, args.method, args.peds, args.near, args.shadow)
        for p in args.predictors
        for s in seeds
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(trial, jobs))
    wall = time.perf_counter() - t0

    table = Table(
        title=f"Passing people: {args.method}, corridor, {args.peds} people, "
        f"{len(seeds)} seeds (within {args.near} m of the plan)"
    )
    for col in (
        "predictor",
        "duration s",
        "passing steps",
        "speed m/s",
        "< 0.6 m/s",
        "error 4 s m",
        "error 4 s, others m",
        "clearance gap m",
        "towards robot m",
        "closer share",
    ):
        table.add_column(col, justify="right")
    summary = {}
    for p in (f"{q} (shadow)" if args.shadow else q for q in args.predictors):
        rs = [r for r in rows if r["predictor"] == p]
        d = np.array([r["duration_s"] for r in rs])
        ci = 1.96 * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
        # Step-weighted means over every seed's passing steps.
        w = np.array([r["passing_steps"] for r in rs], float)

        def mean(key: str, rs: list[dict] = rs, w: np.ndarray = w) -> float:
            x = np.array([r[key] for r in rs], float)
            ok = np.isfinite(x) & (w > 0)
            return float((x[ok] * w[ok]).sum() / w[ok].sum()) if ok.any() else float("nan")

        summary[p] = {
            "duration_s": float(d.mean()),
            "duration_ci95": float(ci),
            "passing_steps": int(w.sum()),
            "passing_speed_mps": mean("passing_speed_mps"),
            "slow_steps": int(sum(r["slow_steps"] for r in rs)),
            "error_end_m": mean("error_end_m"),
            "error_end_elsewhere_m": float(
                np.nansum([r["error_end_elsewhere_m"] * r["elsewhere_steps"] for r in rs])
                / max(sum(r["elsewhere_steps"] for r in rs), 1)
            ),
            "clearance_gap_m": mean("clearance_gap_m"),
            "towards_robot_m": float(
                np.nansum([r["towards_robot_m"] * r["lateral_steps"] for r in rs])
                / max(sum(r["lateral_steps"] for r in rs), 1)
            ),
            "closer_share": mean("closer_share"),
            "outcomes": {
                o: sum(r["outcome"] == o for r in rs) for o in ("goal", "collision", "timeout")
            },
        }
        s = summary[p]
        table.add_row(
            p,
            f"{s['duration_s']:.2f} ± {s['duration_ci95']:.2f}",
            str(s["passing_steps"]),
            f"{s['passing_speed_mps']:.2f}",
            str(s["slow_steps"]),
            f"{s['error_end_m']:.2f}",
            f"{s['error_end_elsewhere_m']:.2f}",
            f"{s['clearance_gap_m']:+.2f}",
            f"{s['towards_robot_m']:+.2f}",
            f"{s['closer_share']:.2f}",
        )
    console.print(table)
    console.print(
        "duration: mean ± 95 % CI over seeds; the rest over the passing steps: the robot's speed, "
        "steps below 0.6 m/s, the passing person's error at 4 s (and that of the walking people "
        "not passing, over their own steps), predicted − actual clearance to the plan, the 4 s "
        "error across the person's way towards the robot's side, share of steps predicted > 0.2 m "
        "closer"
    )
    console.print(
        f"CPU: {cpu_name()}; {len(jobs)} trials in {wall:.0f} s on {args.workers} process(es)"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    payload = {
        "cpu": cpu_name(),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "wall_s": wall,
        "summary": summary,
        "trials": rows,
    }
    (args.out / "passing.json").write_text(json.dumps(payload, indent=1))
    console.print(f"wrote {args.out / 'passing.json'}")


if __name__ == "__main__":
    main()
