"""Each behaviour fix of the planner on and off, on the benchmark trial where its failure was
found: what the fix changes, measured.

`tests/sim/test_closed_loop.py` checks the fixed side of each case (a closed-loop episode each);
the side without the fix is measured here rather than in the suite (about a minute of CPU
more). "Without" is the planner of the time the failure was found: later fixes that also
avoid it are turned off with it (named in `off`).

    python benchmarks/counterfactuals.py --out out/counterfactuals
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.experiments.bench import Job, run_jobs
from xrdt.experiments.executors import default_workers

console = Console()

# The lane of the time before `LaneParams.along` (counted everywhere, not only in corridors).
OLD_LANE = {"lane": {"along": 90}}


@dataclass(frozen=True)
class Case:
    """One fix: the trial, the planner overrides that remove it, and the failure they bring back
    (`metric` above `threshold`, or below it when `above` is False)."""

    fix: str
    short: str
    method: str
    scenario: str
    peds: int
    seed: int
    off: dict[str, Any]
    metric: str
    threshold: float
    above: bool = True
    test: str = ""
    note: str = ""
    on: dict[str, Any] = field(default_factory=dict)


CASES = [
    Case(
        "waiting pose (planning/passages.py)",
        "waiting pose",
        "ha-mppi",
        "doorway",
        4,
        1,
        {"passages": {"enabled": False}, "cost_params": OLD_LANE, "steer_offsets": ()},
        "waiting_turn_rad",
        math.pi / 2,
        test="test_waits_in_front_of_a_doorway_and_not_beside_it",
        note="waits beside the opening and turns into it",
    ),
    Case(
        "waiting spin cost (PreferenceParams.waiting_spin)",
        "waiting spin",
        "ha-mppi",
        "doorway",
        4,
        7,
        {"cost_params": {"preference": {"waiting_spin": 2.0}}},
        "waiting_turn_rad",
        math.pi / 2,
        test="test_holds_its_heading_on_the_way_to_a_waiting_pose",
        note="its heading drifts on the way to the waiting pose",
    ),
    Case(
        "a person turning towards the robot counts as coming (LaneParams.cross)",
        "lane: crossing counts",
        "ha-mppi-xr",
        "t_junction",
        2,
        3,
        {"cost_params": {"lane": {"cross": 1e-3}}, "steer_offsets": ()},
        "waiting_turn_rad",
        math.pi / 2,
        test="test_keeps_its_lane_while_someone_crosses_at_a_t_junction",
        note="cuts behind the person into the junction's mouth",
    ),
    Case(
        "leaving a person it stands too close to (risk.passive_retreat), corridor-only lane",
        "passive retreat",
        "ha-mppi",
        "room",
        3,
        3,
        {"risk": {"passive_retreat": False}, "cost_params": OLD_LANE, "steer_offsets": ()},
        "path_ratio",
        1.1,
        test="test_leaves_the_room_door_by_the_short_way",
        note="robot and person wait for each other in the door; then the long way round",
    ),
    Case(
        "steering samples (MPPIConfig.steer_offsets)",
        "steering samples",
        "ha-mppi",
        "corridor_narrow",
        2,
        27,
        {"steer_offsets": ()},
        "min_distance_m",
        0.81,
        above=False,
        test="test_stands_at_the_wall_to_let_someone_pass_in_a_narrow_corridor",
        note="stops 0.24 m from the wall; the person squeezes past",
    ),
]

COLUMNS = (
    ("success", "ok"),
    ("collision_with", "hit"),
    ("waiting_turn_rad", "turn"),
    ("path_ratio", "path"),
    ("min_distance_m", "dist."),
    ("robot_duration_s", "robot s"),
)


def _cell(row: dict[str, Any], key: str) -> str:
    v = row[key]
    if key == "success":
        return "yes" if v else "no"
    if key == "collision_with":
        return v or "-"
    return f"{v:.3f}" if key == "min_distance_m" else f"{v:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("out/counterfactuals"))
    args = ap.parse_args()
    jobs = []
    for c in CASES:
        for planner in (c.on, c.off):
            jobs.append(Job(c.method, c.scenario, c.peds, c.seed, planner=planner))
    t0 = time.perf_counter()
    rows = run_jobs(jobs, args.workers or default_workers())
    wall = time.perf_counter() - t0
    table = Table(
        title=f"Each fix with and without, one trial each ({cpu_name()}, {wall:.0f} s)",
        caption="turn: waiting turn (rad); path: path / shortest free path; dist.: least "
        "robot-person distance (m); back: the failure comes back without the fix",
    )
    for head in ("fix", "trial", "", *(h for _, h in COLUMNS), "back"):
        table.add_column(head)
    out = []
    for i, c in enumerate(CASES):
        on, off = rows[2 * i], rows[2 * i + 1]
        value = off[c.metric]
        back = value > c.threshold if c.above else value < c.threshold
        sign = ">" if c.above else "<"
        trial = f"{c.scenario} s{c.seed}" + (" XR" if c.method.endswith("-xr") else "")
        table.add_row(c.short, trial, "with", *(_cell(on, k) for k, _ in COLUMNS), "")
        verdict = "yes" if back else f"NO ({c.metric} {sign} {c.threshold:g})"
        table.add_row("", "", "w/o", *(_cell(off, k) for k, _ in COLUMNS), verdict)
        keep = [k for k, _ in COLUMNS]
        out.append(
            {
                "fix": c.fix,
                "short": c.short,
                "method": c.method,
                "scenario": c.scenario,
                "peds": c.peds,
                "seed": c.seed,
                "off": c.off,
                "failure": c.note,
                "metric": c.metric,
                "threshold": c.threshold,
                "failure_back_without": bool(back),
                "test": f"tests/sim/test_closed_loop.py::{c.test}",
                "with": {k: on[k] for k in keep},
                "without": {k: off[k] for k in keep},
            }
        )
    console.print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "counterfactuals.json"
    path.write_text(json.dumps({"cpu": cpu_name(), "wall_s": wall, "cases": out}, indent=2))
    console.print(f"wrote {path}")


if __name__ == "__main__":
    main()
