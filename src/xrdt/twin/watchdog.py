"""The safety watchdog: why the robot must hold now (an empty list: it may move).

Holds on: robot odometry older than `odom_max_age`; a tracked person whose newest observation is
older than `person_max_age` (until they are fresh again or dropped after `forget_after`); a
planning deadline missed by the latest tick; the operator who set the goal disconnected; the
estop. The hub checks at `check_hz` between ticks and at every tick, and publishes zero velocity
on a hold at once (DESIGN.md: a hold is never queued behind planning).
"""

from __future__ import annotations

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
    for tid, age in sorted(snap.ages.items()):
        if age > cfg.person_max_age:
            out.append(f"person {tid} ({snap.sources[tid]}) unseen for {1e3 * age:.0f} ms")
    if deadline_missed:
        out.append("planning deadline missed")
    if cfg.hold_on_operator_loss and snap.operator_lost:
        out.append("operator disconnected")
    return out
