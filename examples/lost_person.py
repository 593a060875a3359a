"""People who vanish in front of the robot: the hub, the sim robot and two simulated people as
separate processes on loopback; the process streaming the people is killed (SIGKILL) while the
robot drives at them; the robot creeps until an operator clears them, then reaches its goal.

    python examples/lost_person.py --out out/lost_person [--variant headsets tracker one-of-two]

Writes OUT/lost_person.png (commanded speed against time since the kill) and OUT/drills.json.
About 40 s per variant.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from xrdt.twin.clients.vanish import VARIANTS, plot, vanish_drill


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/lost_person"))
    ap.add_argument("--variant", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    drills = []
    for v in args.variant:
        d = vanish_drill(args.out / v, v, seed=args.seed)
        drills.append(d)
        at = "-" if d.t_reached is None else f"{d.t_reached:.1f} s"
        print(f"{v:11s} max v 6-14 s after the kill {d.max_speed(6, 14):.2f} m/s; lost "
              f"{sorted(d.lost)}; cleared {d.cleared} at {d.t_clear:.1f} s; goal reached "
              f"{d.reached} ({at})")  # fmt: skip
    plot(drills, args.out / "lost_person.png")
    (args.out / "drills.json").write_text(json.dumps([d.as_dict() for d in drills], indent=1))
    print(f"wrote {args.out / 'lost_person.png'}")


if __name__ == "__main__":
    main()
