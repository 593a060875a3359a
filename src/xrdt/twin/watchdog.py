"""The safety watchdog: why the robot must hold now (an empty list: it may move), and how fast
it may go near people the twin has lost.

Holds on: robot odometry older than `odom_max_age`; a planning deadline missed by the latest
tick; the operator who set the goal disconnected; the estop; a twin state or tick that failed.
A person unseen for `person_max_age` is lost (twin/lost.py): the planner keeps the robot away
from where they could be, and `speed_limit` caps the robot at the creep speed while their
region is within `clearance` of it. The hub checks at `check_hz` between ticks and at every
tick, and publishes zero velocity on a hold at once (DESIGN.md: a hold is never queued behind
planning).
"""

from __future__ import annotations

import math

from xrdt.twin.config import WatchdogConfig
from xrdt.twin.state import Snapshot


def hold_reasons(snap: Snapshot, cfg: WatchdogConfig, deadline_missed: bool = False) -> list[str]:
    """Why the robot must hold at the snapshot (readable strings; [] when it may move)."""
    out: list[str] = []
    if snap.estop:
        out.append("estop")
    if snap.robot is None:
        out.append("no odometry")
    elif snap.robot_age > cfg.odom_max_age:
        out.append(f"odometry {1e3 * snap.robot_age:.0f} ms old")
    if deadline_missed:
        out.append("planning deadline missed")
    if cfg.hold_on_operator_loss and snap.operator_lost:
        out.append("operator disconnected")
    return out


def speed_limit(snap: Snapshot, cfg: WatchdogConfig, radius: float) -> tuple[float, list[str]]:
    """The robot's speed limit (m/s; inf: none) for the lost people near it, and why.

    radius: the robot's footprint radius, m; a region counts as near when its nearest cell is
    within radius + clearance of the robot's centre."""
    limit, why = math.inf, []
    reach = radius + cfg.lost.clearance
    for tid, lost in sorted(snap.lost.items()):
        if lost.distance <= reach:
            limit = min(limit, cfg.lost.creep_speed)
            why.append(
                f"slow: lost person {tid} ({lost.source}, unseen {snap.t - lost.since:.1f} s) "
                f"could be {max(lost.distance - radius, 0.0):.1f} m from the robot"
            )
    return limit, why
