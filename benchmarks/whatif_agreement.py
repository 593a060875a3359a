"""Closed-loop what-if agreement: does the what-if service predict what the robot then does?

Per seed and strategy (default: yield and pass_left), one networked episode of the corridor
(`xrdt live`'s: the hub, the sim robot and the sim headsets as separate processes on loopback),
the hub's planner following the strategy from the start. As the goal goes out, the what-if
service is asked (its rollouts long enough to reach the goal); its predicted time to the goal for
that strategy is compared with the executed one, measured from the what-if's snapshot on the
hub's clock. A prediction agrees when the executed time lies within the rollouts' 5–95 %
spread (the what-if's prediction interval for one run); the 95 % confidence interval of the mean
is also reported, as is whether the strategies' order and difference are predicted.

    python benchmarks/whatif_agreement.py --seeds 20 --out out/agreement
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.twin.clients.live import live_episode

console = Console()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/agreement"))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--strategies", nargs="+", default=["yield", "pass_left"])
    ap.add_argument("--peds", type=int, default=2)
    ap.add_argument("--duration", type=float, default=25.0, help="what-if rollout length, s")
    ap.add_argument("--rollouts", type=int, default=16)
    ap.add_argument(
        "--threads", type=int, default=1, help="torch threads of the hub's what-if (its default: 1)"
    )
    ap.add_argument(
        "--history",
        type=float,
        default=3.5,
        help="s the people walk, tracked, before the goal and the what-if: the second person "
        "starts 1 s late, and with 2 s the Kalman filter still had them at half their speed",
    )
    args = ap.parse_args()
    rows = []
    whatif = {"duration": args.duration, "rollouts": args.rollouts, "threads": args.threads}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for s in args.strategies:
            row = live_episode("corridor", args.peds, seed, False, args.out / f"{s}/seed{seed}",
                               history=args.history, strategy=s, whatif=whatif)  # fmt: skip
            lo, hi = row.get("predicted_ttg_spread", [np.nan, np.nan])
            ex = row.get("executed_ttg_s", np.nan)
            row["within_spread"] = bool(lo <= ex <= hi)
            clo, chi = row.get("predicted_ttg_ci", [np.nan, np.nan])
            row["within_ci"] = bool(clo <= ex <= chi)
            rows.append(row)
            pred = row.get("predicted_ttg_s", np.nan)
            wall = row.get("whatif_wall_ms", np.nan) / 1e3
            console.print(
                f"seed {seed} {s:10s} predicted {pred:5.2f} s [{lo:.2f}, {hi:.2f}]  executed "
                f"{ex:5.2f} s  outcome {row['outcome']}  what-if {wall:.1f} s"
            )
            (args.out / "rows.json").write_text(json.dumps(rows, indent=2, default=str))
    table = Table(title=f"what-if vs executed, corridor, {args.peds} people, {args.seeds} seeds "
                  f"— {cpu_name()}")  # fmt: skip
    for col in ("strategy", "runs", "predicted (s)", "executed (s)", "|error| median (s)",
                "in 5–95 % spread", "in 95 % CI of mean"):  # fmt: skip
        table.add_column(col, justify="right")
    summary = {}
    for s in args.strategies:
        sel = [
            r for r in rows if r["strategy"] == s and np.isfinite(r.get("executed_ttg_s", np.nan))
        ]
        pred = np.array([r["predicted_ttg_s"] for r in sel])
        ex = np.array([r["executed_ttg_s"] for r in sel])
        within = np.mean([r["within_spread"] for r in sel]) if sel else np.nan
        in_ci = np.mean([r["within_ci"] for r in sel]) if sel else np.nan
        summary[s] = {"runs": len(sel), "predicted_mean": float(pred.mean()) if sel else None,
                      "executed_mean": float(ex.mean()) if sel else None,
                      "abs_error_median": float(np.median(np.abs(pred - ex))) if sel else None,
                      "within_spread": float(within), "within_ci": float(in_ci)}  # fmt: skip
        table.add_row(s, str(len(sel)), f"{pred.mean():.2f}" if sel else "—",
                      f"{ex.mean():.2f}" if sel else "—",
                      f"{np.median(np.abs(pred - ex)):.2f}" if sel else "—",
                      f"{within:.0%}", f"{in_ci:.0%}")  # fmt: skip
    console.print(table)
    if len(args.strategies) == 2:
        a, b = args.strategies
        pairs = []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            ra = next((r for r in rows if r["seed"] == seed and r["strategy"] == a), None)
            rb = next((r for r in rows if r["seed"] == seed and r["strategy"] == b), None)
            if (
                ra
                and rb
                and np.isfinite(ra["executed_ttg_s"])
                and np.isfinite(rb["executed_ttg_s"])
            ):
                pairs.append((ra["predicted_ttg_s"] - rb["predicted_ttg_s"],
                              ra["executed_ttg_s"] - rb["executed_ttg_s"]))  # fmt: skip
        if pairs:
            p = np.array(pairs)
            same = float(np.mean(np.sign(p[:, 0]) == np.sign(p[:, 1])))
            summary["difference"] = {"predicted_mean": float(p[:, 0].mean()),
                                     "executed_mean": float(p[:, 1].mean()),
                                     "same_sign": same, "pairs": len(p)}  # fmt: skip
            console.print(
                f"{a} − {b}: predicted {p[:, 0].mean():+.2f} s, executed "
                f"{p[:, 1].mean():+.2f} s; same sign in {same:.0%} of {len(p)} seeds"
            )
    result = {"machine": cpu_name(), "summary": summary, "rows": rows}
    (args.out / "agreement.json").write_text(json.dumps(result, indent=2, default=str))
    console.print(f"wrote {args.out / 'agreement.json'}")


if __name__ == "__main__":
    main()
