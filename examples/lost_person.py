"""People who vanish in front of the robot: the hub, the sim robot and two simulated people as
separate processes on loopback; the process streaming the people is killed (SIGKILL) while the
robot drives at them; the robot creeps until an operator clears them, then reaches its goal.

    python examples/lost_person.py --out out/lost_person [--variant headsets tracker one-of-two]
                                   [--seeds 0 1 2 3 4]

Writes OUT/lost_person.png (commanded speed against time since the kill, every run),
OUT/drills.json and a table per variant over the seeds. About 45 s per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from xrdt.twin.clients.vanish import VARIANTS, plot, vanish_drill


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/lost_person"))
    ap.add_argument("--variant", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    args = ap.parse_args()
    drills, rows = [], []
    for v in args.variant:
        for seed in args.seeds:
            d = vanish_drill(args.out / f"{v}-seed{seed}", v, seed=seed)
            drills.append(d)
            after = None if d.t_reached is None or d.t_clear is None else d.t_reached - d.t_clear
            rows.append((v, seed, d.max_speed(-2, 0), d.max_speed(6, 14), len(d.lost),
                         d.reached, after))  # fmt: skip
            then = f" {after:.1f} s after the clear" if after else ""
            print(f"{v:11s} seed {seed}: max v before the kill {rows[-1][2]:.2f}, 6-14 s after "
                  f"{rows[-1][3]:.2f} m/s; lost {sorted(d.lost)}; cleared {d.cleared}; goal "
                  f"reached {d.reached}{then}")  # fmt: skip
    print("\n| variant | runs | max v 6–14 s after the kill (m/s): median [min, max] | "
          "reached the goal | s from the clear to the goal: median [min, max] |")  # fmt: skip
    print("|---|---:|---|---:|---|")
    for v in args.variant:
        mine = [r for r in rows if r[0] == v]
        fast = np.array([r[3] for r in mine])
        took = np.array([r[6] for r in mine if r[6] is not None])
        span = f"{np.median(took):.1f} [{took.min():.1f}, {took.max():.1f}]" if len(took) else "–"
        print(f"| {v} | {len(mine)} | {np.median(fast):.2f} [{fast.min():.2f}, {fast.max():.2f}] "
              f"| {sum(r[5] for r in mine)}/{len(mine)} | {span} |")  # fmt: skip
    plot(drills, args.out / "lost_person.png")
    (args.out / "drills.json").write_text(json.dumps([d.as_dict() for d in drills], indent=1))
    print(f"\nwrote {args.out / 'lost_person.png'}")


if __name__ == "__main__":
    main()
