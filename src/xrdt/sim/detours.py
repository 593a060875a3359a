"""A person blocked by a robot that stands still walks round it.

Both crowd models steer every person straight at their next waypoint and leave the rest to local
forces (social force) or velocity obstacles (ORCA). When the robot stands on, or right in front
of, that waypoint, the straight drive points through the robot's body and the local avoidance
cancels it: the person stays pressed against the robot, and a robot that waits for them waits for
ever (DRA-MPPI in `room`, seed 2: person 2 pushed for 22 s towards a via point 0.42 m behind the
robot). Pedestrians do not do that; they re-route round an obstacle in their way, choosing the
way that minimises the detour to their destination (Moussaïd, Helbing & Theraulaz, "How simple
rules determine pedestrian behavior and crowd disasters", PNAS 108 (2011) 6884–6888: a walker
heads in the direction that minimises the remaining distance to the destination among the
directions free of obstacles).

Here, a person who has been pressed against a still robot for `patience` seconds while wanting
to walk into it, and has made less than `stuck_speed` × `patience` of way meanwhile (the body
forces make them rock to and fro rather than stand), follows the shortest free path (a
`geometry.GeodesicField` over the walls and the robot's body, grown by `margin`) to their
waypoint, or to the waypoint after it when the robot covers that one, until the waypoint is in
sight or the robot moves. Only this blocked case uses a map; unblocked people walk as before, so
the rule changes nothing where nobody is stuck.

`patience`, `stuck_speed`, `contact_gap` and `margin` are ours: the cited work gives no value for
them. None was tuned to a benchmark result.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import FreeGrid, GeodesicField, World


class DetourParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    patience: float = Field(
        2.0, gt=0, description="time pressed against a still robot before walking round it, s"
    )
    stuck_speed: float = Field(
        0.2,
        gt=0,
        description="below this speed, m/s, the robot stands still, and a person whose mean speed "
        "over `patience` stays below it makes no way",
    )
    contact_gap: float = Field(
        0.3,
        ge=0,
        description="a gap between the bodies below this counts as pressed, m "
        "(the body force's range B, Helbing & Molnár 1995)",
    )
    margin: float = Field(
        0.1, ge=0, description="room kept from the robot's body on the way round it, m"
    )
    res: float = Field(0.1, gt=0, description="grid spacing of the way round, m")


def robot_polygon(centre: np.ndarray, radius: float, sides: int = 16) -> np.ndarray:
    """(sides, 2) vertices of a regular polygon that contains the disc (centre (2,), radius m)."""
    a = 2 * math.pi * np.arange(sides) / sides
    r = radius / math.cos(math.pi / sides)
    return np.asarray(centre, dtype=np.float64)[:2] + r * np.stack((np.cos(a), np.sin(a)), -1)


class Detours:
    """Per-person detour state for H people: how long each has been blocked, and the field
    (None: walking normally) with the robot position it was built for."""

    def __init__(self, size: int, world: World | None, params: DetourParams) -> None:
        self.params = params
        self.polygons = [] if world is None else list(world.polygons)
        self.blocked = np.zeros(size)  # s pressed against the robot
        self.since = np.zeros((size, 2))  # where each person was when that began
        self.field: list[GeodesicField | None] = [None] * size
        self.anchor = np.zeros((size, 2))  # robot position each field was built for
        self.count = 0

    def steer(
        self,
        dt: float,
        pos: np.ndarray,
        radius: np.ndarray,
        e: np.ndarray,
        active: np.ndarray,
        targets: list[np.ndarray],
        robot_pos: np.ndarray,
        robot_vel: np.ndarray,
        robot_radius: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired directions (H, 2) bent round a blocking robot, and the number of waypoints
        (H,) each person skips because the robot covers them. targets[i]: person i's remaining
        waypoints (W_i, 2), the current one first; e: the straight directions (H, 2)."""
        p = self.params
        e = e.copy()
        skip = np.zeros(len(pos), dtype=int)
        # One robot (2,), or each person's own (H, 2) when one crowd steps several worlds.
        rps = np.broadcast_to(np.asarray(robot_pos, dtype=np.float64)[..., :2], (len(pos), 2))
        stills = (
            np.linalg.norm(
                np.broadcast_to(np.asarray(robot_vel, dtype=np.float64)[..., :2], (len(pos), 2)),
                axis=-1,
            )
            < p.stuck_speed
        )
        # Only people walking into a still robot next to them, or walking round one, need the
        # per-person steps below; the others are decided for all at once.
        away_all = pos - rps
        gap_all = np.linalg.norm(away_all, axis=1) - radius - robot_radius
        into_all = (e * -away_all).sum(1) > 0.5 * np.linalg.norm(away_all, axis=1)
        has_field = np.array([f is not None for f in self.field], dtype=bool)
        needs = active & (has_field | (stills & into_all & (gap_all < p.contact_gap)))
        self.blocked[~needs] = 0.0
        for i in np.nonzero(~active & has_field)[0]:
            self.field[i] = None
        for i in np.nonzero(needs)[0]:
            rp, robot_still = rps[i], bool(stills[i])
            f = self.field[i]
            if f is not None:
                moved = np.linalg.norm(rp - self.anchor[i]) > p.margin + p.contact_gap
                if moved or f.in_sight_at(pos[i : i + 1])[0]:
                    self.field[i] = None
                else:
                    e[i] = f.direction_at(pos[i : i + 1])[0]
                    continue
            away = pos[i] - rp
            gap = float(np.linalg.norm(away)) - radius[i] - robot_radius
            into = float(e[i] @ -away) > 0.5 * float(np.linalg.norm(away))  # within 60° of it
            if not (robot_still and into and gap < p.contact_gap):
                self.blocked[i] = 0.0
                continue
            if self.blocked[i] == 0.0:
                self.since[i] = pos[i]
            self.blocked[i] += dt
            if self.blocked[i] < p.patience - 1e-9:
                continue
            made = float(np.linalg.norm(pos[i] - self.since[i]))
            self.blocked[i] = 0.0
            if made >= p.stuck_speed * p.patience:
                continue
            built = self._plan(pos[i], radius[i], targets[i], rp, robot_radius)
            if built is None:
                continue
            self.field[i], skip[i] = built
            self.anchor[i] = rp
            self.count += 1
            e[i] = built[0].direction_at(pos[i : i + 1])[0]
        return e, skip

    def _plan(
        self,
        pos: np.ndarray,
        radius: float,
        targets: np.ndarray,
        robot_pos: np.ndarray,
        robot_radius: float,
    ) -> tuple[GeodesicField, int] | None:
        """The field to the first remaining waypoint the robot does not cover, and how many were
        skipped to reach it; None when the robot covers the last one, or when no free way leads
        round the robot to the waypoint (a gap narrower than the person: they squeeze on as
        before)."""
        p = self.params
        body = robot_polygon(robot_pos, robot_radius + p.margin)
        world = World(polygons=[*self.polygons, body], name="detour")
        for k, target in enumerate(targets):
            goal = np.asarray(target, dtype=np.float64)[:2]
            if float(world.sdf(goal[None])[0]) < radius:
                continue
            grid = FreeGrid.build(world, radius, p.res, (goal, pos))
            cell, off = grid.nearest(pos)
            if off > p.margin + p.contact_gap:  # hemmed in: no free cell next to the person
                return None
            if not np.isfinite(grid.distances_from(goal)[grid.idx == cell][0]):
                return None
            return GeodesicField(world, goal, radius, res=p.res, grid=grid, host_only=True), k
        return None
