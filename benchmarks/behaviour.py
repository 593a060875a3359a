"""Closed-loop behaviour per scenario: what each method hits and how the robot waits.

For every scenario (the shipped ones by default, or the files / names given) and every method,
runs `--trials` seeded trials through the benchmark's job runner (the same physics, noise and
predictors as `xrdt bench`) and reports per (scenario, method):

* contacts: wall and person contacts (`collision_with` of each trial) and timeouts;
* waiting: the largest heading range swept in one wait (`waiting_sweep_rad`; a loop is 2π,
  jitter cancels), the largest cumulative heading change while waiting (`waiting_turn_rad`;
  jitter adds up) and the largest path length / shortest collision-free path (`path_ratio`,
  successful trials); the issue's bounds are π/2 and 1.1.

    python benchmarks/behaviour.py --trials 10 --out out/behaviour
    python benchmarks/behaviour.py --scenarios corridor_narrow doorway --methods ha-mppi vanilla
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.bench import METHODS, Job, run_jobs
from xrdt.experiments.executors import default_workers
from xrdt.sim.scenario import list_scenarios

console = Console()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=None, help="names or files (default: all)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--peds", type=int, default=None, help="people per trial (default: all)")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default="husky")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("out/behaviour"))
    args = ap.parse_args()
    scenarios = args.scenarios or list_scenarios()
    workers = args.workers or default_workers()
    from xrdt.sim.scenario import load_scenario

    jobs = []
    for sc in scenarios:
        peds = args.peds if args.peds is not None else len(load_scenario(sc).pedestrians)
        for m in args.methods:
            for k in range(args.trials):
                jobs.append(Job(m, sc, peds, args.seed + k, robot=args.robot))
    t0 = time.perf_counter()
    rows = run_jobs(jobs, workers)
    wall = time.perf_counter() - t0
    summary = []
    for sc in scenarios:
        for m in args.methods:
            sel = [r for r in rows if r["scenario"] == sc and r["method"] == m]
            ok = [r for r in sel if r["success"]]
            summary.append(
                {
                    "scenario": sc,
                    "method": m,
                    "peds": sel[0]["peds"],
                    "trials": len(sel),
                    "successes": len(ok),
                    "wall_contacts": sum(r["collision_with"] == "wall" for r in sel),
                    "person_contacts": sum(r["collision_with"].startswith("person") for r in sel),
                    "timeouts": sum(bool(r["timeout"]) for r in sel),
                    "max_waiting_turn_rad": max(r["waiting_turn_rad"] for r in sel),
                    "median_waiting_turn_rad": float(
                        np.median([r["waiting_turn_rad"] for r in sel])
                    ),
                    "max_waiting_sweep_rad": max(r["waiting_sweep_rad"] for r in sel),
                    "median_waiting_sweep_rad": float(
                        np.median([r["waiting_sweep_rad"] for r in sel])
                    ),
                    "max_path_ratio": max((r["path_ratio"] for r in ok), default=float("nan")),
                    "min_clearance_m": min(r["min_clearance_m"] for r in sel),
                }
            )
    table = Table(title=f"closed-loop behaviour — {args.trials} trials, robot {args.robot}")
    for col in (
        "scenario",
        "method",
        "peds",
        "ok",
        "wall",
        "person",
        "timeout",
        "turn waiting max (rad)",
        "sweep waiting max / median (rad)",
        "path ratio max",
    ):
        table.add_column(col, justify="left" if col in ("scenario", "method") else "right")
    for s in summary:
        table.add_row(
            s["scenario"],
            s["method"],
            str(s["peds"]),
            f"{s['successes']}/{s['trials']}",
            str(s["wall_contacts"]),
            str(s["person_contacts"]),
            str(s["timeouts"]),
            f"{s['max_waiting_turn_rad']:.2f}"
            + (" !" if s["max_waiting_turn_rad"] > math.pi / 2 else ""),
            f"{s['max_waiting_sweep_rad']:.2f}"
            + (" !" if s["max_waiting_sweep_rad"] > math.pi / 2 else "")
            + f" / {s['median_waiting_sweep_rad']:.2f}",
            f"{s['max_path_ratio']:.2f}" + (" !" if s["max_path_ratio"] > 1.1 else ""),
        )
    console.print(table)
    console.print(
        f"{len(jobs)} trials in {wall:.0f} s on {workers} processes ({cpu_name()}); "
        "! marks a bound broken (π/2 rad, 1.1)"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {
        "cpu": cpu_name(),
        "workers": workers,
        "wall_s": wall,
        "robot": args.robot,
        "trials": args.trials,
        "seed": args.seed,
    }
    (args.out / "behaviour.json").write_text(
        json.dumps({"meta": meta, "summary": summary, "trials": rows}, indent=1, default=float)
    )
    console.print(f"wrote {args.out / 'behaviour.json'}")


if __name__ == "__main__":
    main()
