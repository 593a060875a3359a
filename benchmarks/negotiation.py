"""Does seeing the robot's plan help people who negotiate a passing side? (issue 12)

Runs HA-MPPI without and with XR-DT (people plan-unaware / plan-aware) in scenarios where the
passing side is ambiguous (`corridor_centre`: everyone on the centre line; `doorway_meet`: a
crossing at a doorway) and where it is not (`corridor`: people keep to their right), with both
negotiating human models (`social_force_negotiating`, `orca_negotiating`; sim/negotiation.py),
through a resumable sweep (experiments/sweeps.py). Reports per (scenario, human model) the side
switches per trial and the human duration with 95% CIs and Welch's t-test between the two
conditions, plus outcomes.

    python benchmarks/negotiation.py --trials 30 --out out/negotiation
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
from scipy import stats

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.executors import close, make_executor
from xrdt.experiments.sweeps import SweepConfig, SweepGrid, sweep_outputs

console = Console()
SCENARIOS = ["corridor", "corridor_centre", "doorway_meet"]
MODELS = ["social_force_negotiating", "orca_negotiating"]
METRICS = (
    ("side_switches", "side switches / trial"),
    ("human_duration_s", "human duration (s)"),
    ("robot_duration_s", "robot duration (s)"),
)


def _ci(v: np.ndarray) -> tuple[float, float]:
    v = v[np.isfinite(v)]
    if len(v) < 2:
        return (float(v.mean()) if len(v) else float("nan")), float("nan")
    return float(v.mean()), float(
        stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
    )


def _welch(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2 or max(a.std(), b.std()) < 1e-12:
        return float("nan")
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    ap.add_argument("--human-models", nargs="+", default=MODELS)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--executor", default="local")
    ap.add_argument("--address", default=None)
    ap.add_argument("--out", type=Path, default=Path("out/negotiation"))
    args = ap.parse_args()
    cfg = SweepConfig(
        grid=SweepGrid(
            scenario=args.scenarios,
            method=["ha-mppi", "ha-mppi-xr"],
            human_model=args.human_models,
            peds=[2],
        ),
        trials=args.trials,
    )
    ex = make_executor(args.executor, args.workers, args.address)
    t0 = time.perf_counter()
    try:
        res = sweep_outputs(cfg, args.out / "sweep", ex)
    finally:
        close(ex)
    wall = time.perf_counter() - t0
    rows = json.loads((args.out / "sweep" / "results.json").read_text())["trials"]
    table = Table(title=f"Negotiation: HA-MPPI w/o vs w/ XR-DT, {args.trials} trials per row")
    for col in ("scenario", "human model", "XR", "succ/coll/time", *(lab for _, lab in METRICS)):
        table.add_column(col, justify="left" if col in ("scenario", "human model") else "right")
    summary = []
    md = [
        f"Negotiation table: {args.trials} trials per row, 2 people; mean ± 95% CI; p: Welch's "
        "t-test w/o vs w/ XR-DT (robot duration over successful trials).",
        "",
        "| scenario | human model | XR-DT | success / collision / timeout | "
        + " | ".join(lab for _, lab in METRICS)
        + " |",
        "|---|---|---|---|" + "---|" * len(METRICS),
    ]
    for sc in args.scenarios:
        for hm in args.human_models:
            sel = {
                m: [
                    r
                    for r in rows
                    if r["scenario"] == sc and r["human_model"] == hm and r["method"] == m
                ]
                for m in ("ha-mppi", "ha-mppi-xr")
            }
            vals = {
                m: {
                    k: np.array(
                        [
                            r.get(k, np.nan)
                            for r in sel[m]
                            if k != "robot_duration_s" or r["success"]
                        ],
                        dtype=float,
                    )
                    for k, _ in METRICS
                }
                for m in sel
            }
            for m, xr in (("ha-mppi", "w/o"), ("ha-mppi-xr", "w/")):
                rs = sel[m]
                out = "/".join(
                    str(sum(bool(r[k]) for r in rs)) for k in ("success", "collision", "timeout")
                )
                cells, entry = (
                    [],
                    {
                        "scenario": sc,
                        "human_model": hm,
                        "xr": xr == "w/",
                        "trials": len(rs),
                        "outcomes": out,
                    },
                )
                for k, _ in METRICS:
                    mean, hw = _ci(vals[m][k])
                    p = _welch(vals["ha-mppi"][k], vals["ha-mppi-xr"][k])
                    entry[k] = {"mean": mean, "ci95": hw, "p": p}
                    cells.append(
                        f"{mean:.2f} ± {hw:.2f}"
                        + (f" (p={p:.3f})" if xr == "w/" and np.isfinite(p) else "")
                    )
                summary.append(entry)
                table.add_row(sc, hm, xr, out, *cells)
                md.append(f"| {sc} | {hm} | {xr} | {out} | " + " | ".join(cells) + " |")
    console.print(table)
    md += [
        "",
        f"{len(rows)} trials; this run: {res['ran']} trials in {wall:.0f} s on "
        f"{res['workers']} workers ({res['executor']}, {cpu_name()}).",
    ]
    (args.out / "negotiation.md").write_text("\n".join(md) + "\n")
    (args.out / "negotiation.json").write_text(
        json.dumps(
            {"summary": summary, "wall_time_s": wall, "cpu": cpu_name(), "ran": res["ran"]},
            indent=1,
            default=float,
        )
    )
    console.print(
        f"{res['ran']} trials in {wall:.0f} s ({cpu_name()}); wrote {args.out / 'negotiation.md'}"
    )


if __name__ == "__main__":
    main()
