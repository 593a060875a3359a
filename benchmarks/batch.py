"""Batched planning benchmark: one HA-MPPI control step for B independent problems at once
(`MPPIPlanner.step_batch`) against B unbatched `step()` calls, N = 40, dt = 0.1 s.

Each problem is the planner benchmark's encounter (benchmarks/planner.py: a 3.5 m corridor, two
oncoming people predicted by the Kalman filter) with the robot and the people moved by up to
0.3 m, so the B problems differ. For K in {1024, 256} and B in {1, 4, 16, 64}: the median and
p90 wall time of one batched step over >= 20 steps after warm-up, its time per problem, and the
speed-up over B unbatched steps (the unbatched planner's median step × B), measured interleaved
in one process; and one social-force crowd step of B worlds at once (`sim/crowd_batch.py`)
against B separate crowds.

`--baseline REV` also times the unbatched `step()` of the code at git revision REV (its `src/`
extracted to a temporary folder) against this checkout's, in alternating subprocesses (`--rounds`
of each, medians of their medians), which is how "B = 1 is no slower than before" is measured.

    python benchmarks/batch.py --out out/bench [--baseline 8f3c2e1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.encounters import oncoming_encounter
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.types import Prediction

console = Console()


def problems(B: int, seed: int) -> tuple[np.ndarray, np.ndarray, Prediction, object]:
    enc = oncoming_encounter(2)
    rng = np.random.default_rng(seed)
    states = np.tile(enc.state, (B, 1))
    states[:, :2] += rng.uniform(-0.3, 0.3, (B, 2))
    shift = rng.uniform(-0.3, 0.3, (B, 1, 1, 2))
    mean = np.asarray(enc.prediction.mean)[None] + shift
    cov = enc.prediction.cov
    # Stacked, as a simulator of B worlds holds them (step_batch validates them at once).
    preds = Prediction(mean=mean, cov=np.broadcast_to(cov, (B, *np.shape(cov))).copy())
    return states, np.tile(enc.goal, (B, 1)), preds, enc.world


def time_steps(fn, steps: int, warmup: int) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(steps):
        t0 = time.perf_counter()
        fn()
        out.append(1e3 * (time.perf_counter() - t0))
    return np.array(out)


def single_step_times(K: int, steps: int, warmup: int) -> np.ndarray:
    """ms of the unbatched step() of whichever xrdt is importable (also the --single mode)."""
    s, g, p, world = problems(1, 0)
    planner = HAMPPI(MPPIConfig(num_samples=K), world=world, seed=0)
    one = Prediction(mean=p.mean[0], cov=p.cov[0])
    return time_steps(lambda: planner.step(s[0], g[0], one), steps, warmup)


def batch_step_times(K: int, B: int, steps: int, warmup: int) -> np.ndarray:
    s, g, p, world = problems(B, B)
    planner = HAMPPI(MPPIConfig(num_samples=K), world=world, seed=0, batch=B)
    return time_steps(lambda: planner.step_batch(s, g, p), steps, warmup)


def against_baseline(rev: str, samples: list[int], rounds: int, steps: int, threads: int) -> list:
    """[{K, baseline_ms, current_ms, ratio}]: unbatched step() at REV against this checkout."""
    root = Path(__file__).resolve().parent.parent
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(
            ["git", "-C", str(root), "archive", rev, "src"], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        for K in samples:
            got: dict[str, list[float]] = {"baseline": [], "current": []}
            for _ in range(rounds):
                for which, src in (("baseline", Path(tmp) / "src"), ("current", root / "src")):
                    env = {**os.environ, "PYTHONPATH": str(src)}
                    cmd = [sys.executable, __file__, "--single", str(K), "--steps", str(steps),
                           "--threads", str(threads)]  # fmt: skip
                    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
                    got[which].append(float(out.stdout.split()[-1]))
            b, c = float(np.median(got["baseline"])), float(np.median(got["current"]))
            rows.append({"K": K, "baseline_ms": b, "current_ms": c, "ratio": c / b,
                         "rounds": got})  # fmt: skip
    return rows


def crowd_step_times(B: int, steps: int, joint: bool) -> np.ndarray:
    """ms of one step of B corridor worlds' crowds (two people each, each world's robot
    driving): at once (`CrowdBatch`), or as B separate crowds."""
    from xrdt.sim.crowd_batch import CrowdBatch
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario

    spec = load_scenario("corridor")
    trials = [spec.sample(b, peds=2) for b in range(B)]
    world = trials[0].world
    robot = np.column_stack((np.linspace(0.0, 3.0, B), np.zeros(B)))
    vel = np.tile([0.8, 0.0], (B, 1))
    if joint:
        crowd = CrowdBatch([t.walkers for t in trials], world, "social_force")
        fn = lambda: crowd.step(0.1, robot, vel)  # noqa: E731
    else:
        crowds = [CROWDS.get("social_force")(t.walkers, world) for t in trials]

        def fn() -> None:
            for b, c in enumerate(crowds):
                c.step(0.1, robot[b], vel[b])

    return time_steps(fn, steps, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--samples", type=int, nargs="+", default=[1024, 256])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 4, 16, 64])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--baseline", help="git revision whose unbatched step() to compare with")
    ap.add_argument("--rounds", type=int, default=4, help="alternating runs of each (baseline)")
    ap.add_argument("--single", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.single is not None:
        print(float(np.median(single_step_times(args.single, max(args.steps, 40), args.warmup))))
        return
    rows = []
    for K in args.samples:
        single = single_step_times(K, args.steps, args.warmup)
        t1 = float(np.median(single))
        rows.append({"K": K, "B": 1, "api": "step", "median_ms": t1,
                     "p90_ms": float(np.percentile(single, 90))})  # fmt: skip
        for B in args.batches:
            t = batch_step_times(K, B, args.steps, args.warmup)
            med = float(np.median(t))
            rows.append({"K": K, "B": B, "api": "step_batch", "median_ms": med,
                         "p90_ms": float(np.percentile(t, 90)), "per_problem_ms": med / B,
                         "speedup_vs_serial": B * t1 / med})  # fmt: skip
    table = Table(title=f"HA-MPPI step for B problems (N = 40, 2 people each) — {cpu_name()}")
    for col in ("K", "B", "call", "median ms", "p90 ms", "ms per problem", "vs B × step()"):
        table.add_column(col, justify="right")
    for r in rows:
        vs = f"{r['speedup_vs_serial']:.1f}x" if "speedup_vs_serial" in r else "—"
        per = f"{r.get('per_problem_ms', r['median_ms']):.2f}"
        table.add_row(str(r["K"]), str(r["B"]), r["api"], f"{r['median_ms']:.2f}",
                      f"{r['p90_ms']:.2f}", per, vs)  # fmt: skip
    console.print(table)
    crowd_rows = []
    for B in args.batches:
        joint = float(np.median(crowd_step_times(B, args.steps, True)))
        apart = float(np.median(crowd_step_times(B, args.steps, False)))
        crowd_rows.append({"B": B, "joint_ms": joint, "separate_ms": apart})
    ct = Table(title="social-force crowd step for B worlds (2 people each)")
    for col in ("B", "at once ms", "B separate crowds ms", "speed-up"):
        ct.add_column(col, justify="right")
    for r in crowd_rows:
        ct.add_row(str(r["B"]), f"{r['joint_ms']:.2f}", f"{r['separate_ms']:.2f}",
                   f"{r['separate_ms'] / r['joint_ms']:.1f}x")  # fmt: skip
    console.print(ct)
    baseline = []
    if args.baseline:
        baseline = against_baseline(args.baseline, args.samples, args.rounds, 60, args.threads)
        bt = Table(title=f"unbatched step() against {args.baseline} (medians of {args.rounds} "
                   "alternating runs)")  # fmt: skip
        for col in ("K", f"{args.baseline} ms", "this checkout ms", "ratio"):
            bt.add_column(col, justify="right")
        for r in baseline:
            bt.add_row(str(r["K"]), f"{r['baseline_ms']:.2f}", f"{r['current_ms']:.2f}",
                       f"{r['ratio']:.3f}")  # fmt: skip
        console.print(bt)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"cpu": cpu_name(), "threads": args.threads, "torch": torch.__version__,
            "python": platform.python_version()}  # fmt: skip
    path = args.out / "batch.json"
    path.write_text(
        json.dumps(
            {"machine": meta, "rows": rows, "crowd": crowd_rows, "baseline": baseline}, indent=2
        )
    )
    console.print(f"wrote {path}")


if __name__ == "__main__":
    main()
