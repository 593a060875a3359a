"""What-if service benchmark: the wall time of `run_whatif` (twin/whatif.py) for strategies ×
rollouts, from a twin like the hub's in the corridor: the robot at the start, two people walking
towards it, predicted by the Kalman filter after 2 s of tracking; 10 s simulated per rollout.

Per (strategies, rollouts): the median wall time over `--repeats` runs after one warm-up, the
planner calls it made, and the time the same rollouts would take unbatched (the unbatched
planner's measured step × the steps, plus the crowd steps), measured in the same run. The
machine's speed is given by the live planner's unbatched step (K = 1024, two people), the
figure the issue's budget was written against (3.6 ms on an AMD EPYC).

    python benchmarks/whatif.py --out out/bench
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.prediction.kalman import KalmanConfig, KalmanPredictor
from xrdt.sim.scenario import load_scenario
from xrdt.twin.strategies import DEFAULT_STRATEGIES
from xrdt.twin.whatif import TwinView, WhatIfConfig, run_whatif

console = Console()


def corridor_view() -> TwinView:
    world = load_scenario("corridor").sample(0, peds=2).world
    people = np.array([[8.0, 0.5], [10.0, 0.45]])
    vel = np.array([[-1.3, 0.0], [-1.2, 0.0]])
    kf = KalmanPredictor(KalmanConfig())
    for i in range(-20, 1):
        kf.observe(i * 0.1, {j: people[j] + i * 0.1 * vel[j] for j in range(2)})
    pred = kf.predict(40, 0.1)
    return TwinView(t=0.0, robot=np.zeros(5), goal=np.array([16.0, 0.0]), people=people,
                    mean=np.asarray(pred.mean)[..., :2], cov=np.asarray(pred.cov),
                    track_ids=[0, 1], world=world)  # fmt: skip


def step_ms(view: TwinView, K: int, steps: int = 30) -> float:
    from xrdt.types import Prediction

    p = HAMPPI(MPPIConfig(num_samples=K), world=view.world, seed=0)
    pred = Prediction(mean=view.mean, cov=view.cov)
    for _ in range(3):
        p.step(view.robot[:3], view.goal, pred)
    ts = []
    for _ in range(steps):
        t0 = time.perf_counter()
        p.step(view.robot[:3], view.goal, pred)
        ts.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--strategies", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--rollouts", type=int, nargs="+", default=[4, 16])
    ap.add_argument("--samples", type=int, default=WhatIfConfig().samples)
    ap.add_argument("--replan-every", type=int, default=WhatIfConfig().replan_every)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    view = corridor_view()
    live_ms = step_ms(view, 1024)
    small_ms = step_ms(view, args.samples)
    rows = []
    for S in args.strategies:
        for M in args.rollouts:
            cfg = WhatIfConfig(rollouts=M, samples=args.samples, replan_every=args.replan_every,
                               threads=args.threads)  # fmt: skip
            strategies = list(DEFAULT_STRATEGIES[:S])
            run_whatif(view, strategies, cfg, MPPIConfig())  # warm-up: fields, tables
            walls = [run_whatif(view, strategies, cfg, MPPIConfig()).wall_ms
                     for _ in range(args.repeats)]  # fmt: skip
            replans = int(np.ceil(cfg.duration / 0.1 / cfg.replan_every))
            serial = S * M * replans * small_ms
            rows.append({"strategies": S, "rollouts": M, "wall_ms": float(np.median(walls)),
                         "walls_ms": walls, "replans": replans,
                         "serial_planner_ms": serial})  # fmt: skip
    title = (
        f"what-if: strategies × rollouts of 10 s (K = {args.samples}, replan every "
        f"{args.replan_every} steps) — {cpu_name()}, {args.threads} threads"
    )
    table = Table(title=title)
    for col in ("strategies", "rollouts", "wall s", "serial planner alone s", "speed-up"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(str(r["strategies"]), str(r["rollouts"]), f"{r['wall_ms'] / 1e3:.2f}",
                      f"{r['serial_planner_ms'] / 1e3:.1f}",
                      f"{r['serial_planner_ms'] / r['wall_ms']:.1f}x")  # fmt: skip
    console.print(table)
    console.print(
        f"machine: the live planner's step (K = 1024, 2 people) takes {live_ms:.1f} ms here "
        f"(the issue's budget assumed 3.6 ms); K = {args.samples}: {small_ms:.1f} ms"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"cpu": cpu_name(), "threads": args.threads, "torch": torch.__version__,
            "python": platform.python_version(), "live_step_ms": live_ms,
            "small_step_ms": small_ms}  # fmt: skip
    path = args.out / "whatif.json"
    path.write_text(json.dumps({"machine": meta, "rows": rows}, indent=2))
    console.print(f"wrote {path}")


if __name__ == "__main__":
    main()
