"""`xrdt replay FILE`: a hub recording's inputs through the same tick code, compared with what
the hub published.

The recording holds every input in the order the hub handled it and an event at every tick's
snapshot, so feeding the inputs to a fresh `TwinState` and stepping a fresh `TickEngine` (same
config, same seed) at those events rebuilds each tick's snapshot and plan. Compared per tick:
the plan (`/xrdt/plan`, every number), the planner's command (`/xrdt/state.planned`) and the
published command (`/robot/cmd_vel`: the planner's, or zero where the recorded watchdog held).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from xrdt.twin import protocol as proto
from xrdt.twin.record import read_recording
from xrdt.twin.state import state_for
from xrdt.twin.tick import TickEngine, TickOutput, plan_msg


def _numbers(obj: Any) -> list[float]:
    """Every number of a JSON value, depth first in key order."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return []
    if isinstance(obj, int | float):
        return [float(obj)]
    if isinstance(obj, dict):
        return [x for k in sorted(obj) for x in _numbers(obj[k])]
    return [x for v in obj for x in _numbers(v)]


def _max_diff(a: Any, b: Any) -> float:
    x, y = _numbers(a), _numbers(b)
    if len(x) != len(y):
        return float("inf")
    return float(np.max(np.abs(np.subtract(x, y)))) if x else 0.0


@dataclass
class ReplayReport:
    file: str
    ticks: int
    planned_ticks: int  # ticks that ran the planner
    max_plan_diff: float
    max_planned_diff: float
    max_command_diff: float
    mismatched_ticks: list[int] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def exact(self) -> bool:
        return (
            self.ticks > 0
            and max(self.max_plan_diff, self.max_planned_diff, self.max_command_diff) <= 1e-12
            and not self.mismatched_ticks
        )

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "exact": self.exact}

    def summary(self) -> str:
        verdict = "reproduced exactly" if self.exact else "DIFFERS"
        lines = [
            f"{self.file}: {self.ticks} ticks ({self.planned_ticks} planned): {verdict}",
            f"  max |Δ| plan {self.max_plan_diff:.3g}, planner command "
            f"{self.max_planned_diff:.3g}, published command {self.max_command_diff:.3g}",
        ]
        if self.mismatched_ticks:
            lines.append(f"  ticks that differ: {self.mismatched_ticks[:20]}")
        lines += [f"  recording: {p}" for p in self.problems]
        return "\n".join(lines)


def replay_recording(path: str | Path, override: dict[str, Any] | None = None) -> ReplayReport:
    """Replay a hub recording (ValueError when it is not one). `override`: config fields to
    change (e.g. another seed or planner setting): the report then says how far the ticks
    move from what was recorded."""
    rec = read_recording(path)
    cfg = rec.config
    if override:
        from xrdt.experiments.config import merged
        from xrdt.twin.config import HubConfig

        cfg = HubConfig.model_validate(merged(cfg.model_dump(), override))
    state = state_for(cfg)
    engine = TickEngine(cfg)
    replayed: list[TickOutput] = []
    plans: list[dict[str, Any]] = []
    states: list[dict[str, Any]] = []
    tick_cmds: list[dict[str, Any] | None] = []  # the cmd_vel published just before each plan
    last_cmd: dict[str, Any] | None = None
    problems = list(rec.problems)
    for r in rec.records:
        if r.direction == "in":
            if proto.topic_type(r.topic) is None:
                continue
            msg = proto.validate_msg(r.type_name, r.data, r.topic)
            state.ingest(r.topic, r.client, msg, r.t)
        elif r.direction == "event":
            kind = r.data["kind"]
            if kind == "disconnect":
                state.client_left(r.data["client"])
            elif kind == "estop":
                state.set_estop(bool(r.data["value"]))
            elif kind == "strategy":  # chosen by the hub after a what-if
                state.strategy = r.data["name"]
            elif kind == "clear_lost":
                state.clear_lost(r.data.get("ids") or None, r.t, "cleared by an operator")
            elif kind == "tick":
                snap = state.snapshot(r.data["t"])
                snap.samples = r.data.get("samples") or None  # the hub's budget that tick
                if snap.tick != r.data["tick"]:
                    problems.append(f"tick numbering differs at tick {r.data['tick']}")
                replayed.append(engine.step(snap))
        elif r.direction == "out":
            if r.topic == "/robot/cmd_vel":
                last_cmd = r.data
            elif r.topic == "/xrdt/plan":
                plans.append(r.data)
                tick_cmds.append(last_cmd)
            elif r.topic == "/xrdt/state":
                states.append(r.data)
    # A tick publishes cmd_vel, then its plan; holds between ticks publish extra zeros, which
    # replay does not need to reproduce.
    by_tick = {o.tick: o for o in replayed}
    n = min(len(plans), len(states))
    worst_plan = worst_planned = worst_cmd = 0.0
    bad: list[int] = []
    planned_ticks = 0
    for k in range(n):
        st = states[k]
        out = by_tick.get(st["tick"])
        if out is None:
            bad.append(st["tick"])
            continue
        planned_ticks += out.status == "planning"
        again = json.loads(proto.dumps(plan_msg(out, engine.dt)))
        d_plan = _max_diff(again, plans[k])
        d_planned = _max_diff([float(x) for x in out.planned], st["planned"])
        held = st["watchdog"]["state"] == "hold"
        expect = [0.0, 0.0] if held else [float(x) for x in out.planned]
        cap = st["watchdog"].get("speed_limit")
        if not held and st["watchdog"]["state"] == "slow" and cap is not None:
            expect[0] = min(expect[0], float(cap))  # creeping near a lost person
        sent = tick_cmds[k]
        twist = [0.0, 0.0] if sent is None else [sent["linear"]["x"], sent["angular"]["z"]]
        d_cmd = max(_max_diff(expect, st["command"]), _max_diff(expect, twist))
        worst_plan, worst_planned = max(worst_plan, d_plan), max(worst_planned, d_planned)
        worst_cmd = max(worst_cmd, d_cmd)
        if max(d_plan, d_planned, d_cmd) > 1e-12:
            bad.append(st["tick"])
    if len(replayed) > n + 1:  # the last tick may have been cut off by the end of the recording
        problems.append(f"{len(replayed)} ticks replayed, {n} recorded with their outputs")
    return ReplayReport(
        str(path), n, planned_ticks, worst_plan, worst_planned, worst_cmd, bad, problems
    )
