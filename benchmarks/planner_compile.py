"""Eager against torch.compile'd scoring of one HA-MPPI step (every cost term and the chance
constraint on one problem's rollout batch, `total_cost` of `MPPIPlanner._one`'s batch), on the
planner benchmark's problem: K = 1024, N = 40, the
corridor with two oncoming people, one torch thread.

The planner scores eagerly; this measures what compiling that function would give (and what the
compile costs), calls of both interleaved in one process. See docs/decisions/planner-compile.md.

    python benchmarks/planner_compile.py --out out/bench
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.encounters import oncoming_encounter
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.planning.costs import total_cost


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--calls", type=int, default=50)
    args = ap.parse_args()
    torch.set_num_threads(1)
    enc = oncoming_encounter(2)
    planner = HAMPPI(MPPIConfig(num_samples=args.samples), world=enc.world, seed=0)
    seen: dict[str, tuple] = {}
    one = planner._one

    def spy(*a: object) -> object:
        seen["args"] = a
        return one(*a)  # type: ignore[arg-type]

    planner._one = spy  # type: ignore[method-assign]
    for _ in range(3):
        planner.step(enc.state, enc.goal, enc.prediction)
    planner._one = one  # type: ignore[method-assign]
    a = seen["args"]

    def eager(*args: object) -> torch.Tensor:
        return total_cost(planner.terms, one(*args)).total  # type: ignore[arg-type]

    explain = torch._dynamo.explain(eager)(*a)
    compiled = torch.compile(eager, dynamic=False)
    t0 = time.perf_counter()
    compiled(*a)
    compile_s = time.perf_counter() - t0
    for _ in range(3):
        eager(*a), compiled(*a)
    times: dict[str, list[float]] = {"eager": [], "compiled": []}
    for _ in range(args.calls):
        for name, f in (("eager", eager), ("compiled", compiled)):
            t0 = time.perf_counter()
            f(*a)
            times[name].append(1e3 * (time.perf_counter() - t0))
    e_tot, c_tot = eager(*a), compiled(*a)
    rows = {k: {"median_ms": float(np.median(v)), "p90_ms": float(np.percentile(v, 90))}
            for k, v in times.items()}  # fmt: skip
    table = Table(title=f"scoring one step, K = {args.samples}, N = 40 — {cpu_name()}, 1 thread")
    for col in ("", "median ms", "p90 ms"):
        table.add_column(col, justify="right")
    for k, r in rows.items():
        table.add_row(k, f"{r['median_ms']:.2f}", f"{r['p90_ms']:.2f}")
    Console().print(table)
    result = {
        "benchmark": "planner_compile",
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "torch": torch.__version__},
        "graphs": explain.graph_count,
        "graph_breaks": explain.graph_break_count,
        "compile_s": compile_s,
        "rows": rows,
        "max_cost_difference": float((e_tot - c_tot).abs().max()),
    }
    Console().print(
        f"{explain.graph_count} graph(s), {explain.graph_break_count} break(s); first compiled "
        f"call {compile_s:.1f} s; costs agree to {result['max_cost_difference']:.2e}"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "planner_compile.json").write_text(json.dumps(result, indent=2))
    Console().print(f"wrote {args.out / 'planner_compile.json'}")


if __name__ == "__main__":
    main()
