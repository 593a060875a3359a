"""MR-DT: the what-if service's messages, the decision and its reasons, and how they are drawn.

The hub clones the twin for a what-if (`twin_view`), publishes its result on `/xrdt/whatif`
(`whatif_msg`), and, when the operator chooses a strategy on `/xrdt/strategy` (or the hub the
best-ranked one, `HubConfig.auto_strategy`), publishes `/xrdt/decision` (`decision_msg`): the
strategy, why (the person it is about, where and when the robot is predicted to meet them, the
simulated contact probability against σ, the expected time and delay) and the alternatives'
scores. `decision_overlays` puts it in the headset's view: the chosen path highlighted, the
rejected ones faded, and a label at the predicted crossing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from xrdt.geometry import World
from xrdt.twin import messages as m
from xrdt.twin.state import Snapshot
from xrdt.twin.whatif import StrategyOutcome, TwinView, WhatIfResult


def twin_view(snap: Snapshot, out: Any, world: World, dt: float) -> TwinView:
    """The twin at a tick as the what-if service clones it: the snapshot's robot and goal, the
    tick's predictions (`TickOutput`) of the people, the world with its sensed obstacles.
    ValueError when there is nothing to simulate (no odometry, no goal)."""
    if snap.robot is None:
        raise ValueError("no odometry yet: the twin has no robot to simulate")
    if snap.goal is None:
        raise ValueError("no goal: set one on /xrdt/goal before asking what if")
    mean = np.zeros((0, 1, 2)) if out is None else np.asarray(out.mean, dtype=np.float64)
    cov = None if out is None or out.cov is None else np.asarray(out.cov, dtype=np.float64)
    ids = [] if out is None else list(out.track_ids)
    people = mean[:, 0] if len(ids) else np.zeros((0, 2))
    if len(ids) and mean.shape[1] < 2:
        raise ValueError("the predictions are too short to draw walking velocities from")
    return TwinView(t=snap.t, robot=np.asarray(snap.robot, dtype=np.float64),
                    goal=np.asarray(snap.goal, dtype=np.float64), people=people, mean=mean,
                    cov=cov, track_ids=ids, world=world, dt=dt)  # fmt: skip


def _interval(i: Any) -> m.Interval:
    return m.Interval(mean=i.mean, lo=i.lo, hi=i.hi)


def score_msg(o: StrategyOutcome) -> m.StrategyScore:
    return m.StrategyScore(
        name=o.strategy.name, description=o.strategy.description, behaviour=o.strategy.behaviour,
        rank=o.rank, score=o.score, time_to_goal=_interval(o.time_to_goal), reached=o.reached,
        spread=list(o.spread), min_distance=_interval(o.min_distance),
        contact=_interval(o.contact), people_delay=_interval(o.people_delay),
        person=-1 if o.person is None else o.person,
        crossing=[] if o.crossing is None else list(o.crossing),
        path=[m.Vector3(x=float(x), y=float(y)) for x, y in o.path],
    )  # fmt: skip


# A what-if older than this (s from its snapshot) is not the twin now: its decision is shown as
# stale.
CURRENT_S = 1.0


def is_current(res: WhatIfResult | None, now: float) -> bool:
    return res is not None and now - res.t <= CURRENT_S


def whatif_msg(res: WhatIfResult, now: float | None = None) -> dict[str, Any]:
    """now: when it is published (hub clock; None: at its snapshot), for its `age`."""
    return m.WhatIfResult(
        header=m.Header(stamp=m.Time.of(res.t), frame_id="map"),
        duration=res.config.duration,
        rollouts=res.config.rollouts,
        samples=res.config.samples,
        sigma=res.sigma,
        wall_ms=res.wall_ms,
        age=0.0 if now is None else max(0.0, now - res.t),
        strategies=[score_msg(o) for o in res.outcomes],
    ).model_dump()


def reasons(res: WhatIfResult | None, name: str) -> m.DecisionReasons:
    """Why `name`, from a what-if: whom it is about, where and when, risk against σ, delay."""
    if res is None:
        return m.DecisionReasons(text=f"{name}: no what-if yet, so no simulated outcome")
    try:
        o = res.outcome(name)
    except KeyError:
        return m.DecisionReasons(text=f"{name} was not in the last what-if")
    fastest = min(x.time_to_goal.mean for x in res.outcomes)
    r = m.DecisionReasons(
        risk=o.contact.mean, sigma=res.sigma, expected_time_s=o.time_to_goal.mean,
        expected_delay_s=o.time_to_goal.mean - fastest, people_delay_s=o.people_delay.mean,
    )  # fmt: skip
    parts = [f"{name} (rank {o.rank} of {len(res.outcomes)})"]
    if o.person is not None and o.crossing is not None:
        r.person, r.crossing_t = o.person, o.crossing[0]
        r.crossing = m.Vector3(x=o.crossing[1], y=o.crossing[2])
        parts.append(
            f"meets person {o.person} in {o.crossing[0]:.1f} s at "
            f"({o.crossing[1]:.1f}, {o.crossing[2]:.1f})"
        )
    verdict = "within" if o.contact.mean <= res.sigma else "above"
    parts.append(f"contact risk {o.contact.mean:.2f} {verdict} σ = {res.sigma:.2f}")
    parts.append(f"goal in {o.time_to_goal.mean:.1f} s (+{r.expected_delay_s:.1f} s)")
    r.text = "; ".join(parts)
    return r


def decision_msg(res: WhatIfResult | None, name: str, auto: bool, t: float) -> dict[str, Any]:
    """The decision at hub time t; reasons from a what-if older than `CURRENT_S` say so."""
    why = reasons(res, name)
    current = is_current(res, t)
    if res is not None and not current:
        why.text = f"stale (a what-if of {t - res.t:.1f} s ago): {why.text}"
    return m.Decision(
        header=m.Header(stamp=m.Time.of(t), frame_id="map"),
        strategy=name,
        auto=auto,
        reasons=why,
        alternatives=[] if res is None else [score_msg(o) for o in res.outcomes],
        age=-1.0 if res is None else max(0.0, t - res.t),
        current=current,
    ).model_dump()


CHOSEN = {"r": 0.1, "g": 0.75, "b": 0.3, "a": 1.0}
REJECTED = {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.25}
LABEL = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}


def decision_overlays(res: WhatIfResult | None, name: str | None) -> list[dict[str, Any]]:
    """The decision in place (`m.Overlay` layouts): every strategy's mean simulated path, the
    chosen one highlighted and the rejected faded, and a label at the predicted crossing."""
    from xrdt.twin.tick import _overlay, _xyz

    if res is None or name is None:
        return []
    ov = []
    for o in res.outcomes:
        chosen = o.strategy.name == name
        pts = [_xyz(x, y, 0.05) for x, y in o.path.tolist()]
        ov.append(
            _overlay(f"whatif/{o.strategy.name}", "path", pts, color=CHOSEN if chosen else REJECTED)
        )
        if chosen and o.crossing is not None:
            text = f"{name}: person {o.person} in {o.crossing[0]:.1f} s, risk {o.contact.mean:.2f}"
            ov.append(
                _overlay("decision/crossing", "label", [_xyz(o.crossing[1], o.crossing[2], 1.8)],
                         color=LABEL, text=text)
            )  # fmt: skip
    return ov
