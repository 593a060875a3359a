"""A drill of the twin's rule for people who vanish (twin/lost.py), on real processes: the hub
(`xrdt serve`), the sim robot and the simulated people (`xrdt sim-headset`) on loopback. The
robot is sent along the corridor through the people; once it drives, the process that streams
them is killed with SIGKILL (nobody saw them leave); the hub's `/robot/cmd_vel` is followed for
`watch` s; then an operator clears the lost people (`/xrdt/clear_lost`) and the robot should
reach the goal.

Variants: `headsets` (one process streams both people's headsets), `tracker` (both on
`/people/tracked`, a tracker that stops), `one-of-two` (one process per headset; the first is
killed, the second keeps streaming: only the first is lost and cleared).

`examples/lost_person.py` runs it and plots the speeds; `tests/twin/test_lost_live.py` checks it.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.sim.scenario import load_scenario
from xrdt.twin import messages as m
from xrdt.twin.clients.connection import Connection
from xrdt.twin.clients.live import TwinProcesses

#: per variant: the sim-headset processes (their extra arguments); the first is the one killed
VARIANTS: dict[str, list[list[str]]] = {
    "headsets": [[]],
    "tracker": [["--tracker"]],
    "one-of-two": [["--person", "0", "--others", "none"], ["--person", "1", "--others", "none"]],
}


@dataclass
class Drill:
    """What the drill saw: times in s from the kill (hub's commands as the hub sent them)."""

    variant: str
    commands: list[tuple[float, float]] = field(default_factory=list)  # (t, v) of /robot/cmd_vel
    t_clear: float | None = None  # when the operator cleared the lost people
    cleared: list[int] = field(default_factory=list)
    lost: dict[int, str] = field(default_factory=dict)  # track id -> source, lost at the clear
    seen_after_kill: set[int] = field(default_factory=set)  # ids tracked then (not lost)
    slow_reasons: list[str] = field(default_factory=list)  # the first few "slow" reasons
    reached: bool = False
    t_reached: float | None = None
    goal: list[float] = field(default_factory=list)
    robot: list[tuple[float, float, float]] = field(default_factory=list)  # (t, x, y) per tick

    def max_speed(self, t0: float, t1: float) -> float:
        """The largest commanded speed in [t0, t1] s after the kill (-inf: none)."""
        vs = [v for t, v in self.commands if t0 <= t <= t1]
        return max(vs) if vs else -np.inf

    def as_dict(self) -> dict[str, Any]:
        return {
            "variant": self.variant, "commands": self.commands, "t_clear": self.t_clear,
            "cleared": self.cleared, "lost": self.lost,
            "seen_after_kill": sorted(self.seen_after_kill),
            "slow_reasons": self.slow_reasons, "reached": self.reached,
            "t_reached": self.t_reached, "goal": self.goal, "robot": self.robot,
        }  # fmt: skip


def vanish_drill(
    out: Path,
    variant: str = "headsets",
    seed: int = 0,
    watch: float = 14.0,
    reach_timeout: float = 45.0,
    drive_speed: float = 0.5,
    goal: tuple[float, float] | None = None,
) -> Drill:
    """Run the drill (see the module's text); out: the processes' logs and config; goal:
    (x, y) m instead of the corridor trial's (16, 0)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r}: one of {', '.join(VARIANTS)}")
    trial = load_scenario("corridor").sample(seed, 2)
    hub_cfg = {"scenario": "corridor", "seed": seed, "peds": 2, "method": "ha-mppi"}
    robot = ["--scenario", "corridor", "--seed", str(seed)]
    drill = Drill(variant)
    with TwinProcesses(out, hub_cfg, robot, None) as tw:
        people = ["--url", tw.url, "--wait", "120", *robot, "--people", "2"]
        names = [f"people{i}" for i in range(len(VARIANTS[variant]))]
        for name, extra in zip(names, VARIANTS[variant], strict=True):
            tw.start(name, "sim-headset", *people, *extra)
        states: list[dict[str, Any]] = []
        cmds: list[tuple[float, float]] = []
        op = Connection(tw.url)
        try:
            op.subscribe("/xrdt/state", states.append, queue_length=1000)
            op.subscribe(
                "/robot/cmd_vel",
                lambda msg: cmds.append((time.monotonic(), float(msg["linear"]["x"]))),
                queue_length=1000,
            )
            op.advertise("/xrdt/goal", "geometry_msgs/msg/PoseStamped")

            def ready() -> bool:
                return bool(states) and len(states[-1]["people"]) == 2 and bool(states[-1]["robot"])

            _until(ready, 90, "both people and the robot", tw)
            goal_xy = np.asarray(trial.goal if goal is None else goal, float)[:2]
            drill.goal = goal_xy.tolist()
            op.publish(
                "/xrdt/goal",
                m.PoseStamped(
                    header=m.Header(stamp=m.Time.of(time.time())),
                    pose=m.Pose(position=m.Vector3(x=float(goal_xy[0]), y=float(goal_xy[1]))),
                ).model_dump(exclude_none=True),
            )
            _until(lambda: bool(cmds) and cmds[-1][1] > drive_speed, 30, "the robot to drive", tw)
            victim = tw.procs[names[0]]
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=10)
            t_kill = time.monotonic()
            n_before = len(states)
            time.sleep(watch)
            n_clear = len(states)
            lost_now = sorted({p["id"] for p in states[-1]["lost"]})
            ans = op.call_wait("/xrdt/clear_lost", {"ids": lost_now})
            drill.t_clear = time.monotonic() - t_kill
            drill.cleared = list(ans.get("values", {}).get("cleared", []))
            t_end = time.monotonic() + reach_timeout
            while time.monotonic() < t_end and not drill.reached:
                st = states[-1]
                r = st["robot"]
                if r is not None and np.hypot(r["x"] - goal_xy[0], r["y"] - goal_xy[1]) < 0.35:
                    drill.reached, drill.t_reached = True, time.monotonic() - t_kill
                time.sleep(0.05)
        finally:
            op.close()
        # Who was lost and who still seen: the twin's last state before the clear (a stream
        # late for a moment on a busy machine is lost for that moment, and seen again).
        last = states[n_clear - 1] if n_clear > n_before else None
        if last is not None:
            drill.lost = {p["id"]: p["source"] for p in last["lost"]}
            drill.seen_after_kill = {p["id"] for p in last["people"]}
        for st in states[n_before:n_clear]:
            if st["watchdog"]["state"] == "slow" and len(drill.slow_reasons) < 3:
                drill.slow_reasons.append("; ".join(st["watchdog"]["reasons"]))
        drill.commands = [(t - t_kill, v) for t, v in cmds]
        t_wall_kill = time.time() - (time.monotonic() - t_kill)
        drill.robot = [
            (m.stamp_of(st) - t_wall_kill, st["robot"]["x"], st["robot"]["y"])
            for st in states
            if st["robot"] is not None
        ]
    return drill


def _until(pred: Any, timeout: float, what: str, tw: TwinProcesses) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return
        tw.check()
        time.sleep(0.05)
    raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")


def plot(drills: list[Drill], path: Path, window: tuple[float, float] = (6.0, 14.0)) -> None:
    """Commanded speed against time since the kill, one line per drill (matplotlib PNG)."""
    from xrdt.viz import subplots

    fig, ax = subplots(figsize=(8, 3.6))
    ax.axvspan(*window, color="0.9", label=f"{window[0]:g}–{window[1]:g} s after the kill")
    ax.axhline(0.3, color="tab:red", lw=1, ls="--", label="0.3 m/s")
    colours = {v: f"C{i}" for i, v in enumerate(dict.fromkeys(d.variant for d in drills))}
    labelled: set[str] = set()
    for d in drills:  # one colour per variant, one legend entry for its runs
        t, v = zip(*d.commands, strict=True) if d.commands else ((), ())
        n = sum(e.variant == d.variant for e in drills)
        label = None if d.variant in labelled else f"{d.variant} ({n} run{'s' * (n > 1)})"
        labelled.add(d.variant)
        ax.plot(t, v, lw=0.9, color=colours[d.variant], alpha=0.8, label=label)
        if d.t_clear is not None:
            ax.axvline(d.t_clear, color=colours[d.variant], lw=0.6, ls=":")
    ax.axvline(0.0, color="k", lw=1)
    ax.set_xlabel("time since the people's stream was killed (s); dotted: /xrdt/clear_lost")
    ax.set_ylabel("commanded v (m/s)")
    ax.set_xlim(-3, max((d.t_reached or d.t_clear or 20) for d in drills) + 2)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
