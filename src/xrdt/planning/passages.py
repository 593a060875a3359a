"""Narrow passages (doorways, gaps too narrow to pass someone in) and where to wait for them.

A robot that meets people coming through a doorway has to let them out first. Left to the cost
terms alone, MPPI drives as close to the opening as the chance constraint allows, which beside a
doorway is at the hall's wall next to it: waiting there, it then turns by 70–90° into the opening
(issue 12: `doorway` and `doorway_meet` failed the π/2 bound on the turn while waiting in 9 and
6 of 30 trials). People wait in front of a door a step back and to their right of it, facing it,
and let those coming out pass on their left (keep-right; Kruse et al., RAS 2013, survey
legibility and the convention). `PassageYield` does that as a goal selector ahead of the MPPI
update: while someone is predicted to come through a passage on the robot's way, the goal becomes
the waiting pose in front of it; when the passage is clear, the goal is the robot's own again.

Passages are found once per world from its polygons (shapely): two obstacles closer than a
passing width, `2 (r_robot + r_human) + clearance`, and farther apart than the robot needs to fit.
Ours: the selection rule and its parameters are this project's, documented on each field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import torch
from pydantic import BaseModel, ConfigDict, Field
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from xrdt.geometry import World, geodesic_field


class PassageParams(BaseModel):
    """Waiting in front of narrow passages (`MPPIConfig.passages`)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    enabled: bool = Field(
        True,
        description="wait in front of a narrow passage on the robot's way while someone is "
        "predicted to come through it towards the robot (ours; see planning/passages.py)",
    )
    clearance: float = Field(
        0.2,
        ge=0,
        description="a gap narrower than 2 (r_robot + r_human) + this, m, is a passage: robot and "
        "person cannot pass each other in it (1.8 m for the Husky: the 1.6 m doorway is one, the "
        "2.0 m corridor is not)",
    )
    back: float = Field(
        2.0,
        gt=0,
        description="the waiting spot's distance in front of the passage's face, m (ours, "
        "measured: at 1.2 m the robot met the people coming out on its way to the spot and "
        "turned by up to 2.3 rad while waiting in `doorway`)",
    )
    side: float | None = Field(
        None,
        ge=0,
        description="the waiting spot's offset to the right of the passage's axis, m; None: from "
        "where the people are predicted to come out, r_robot + r_human + clearance to the right "
        "of the rightmost of them (seen from the robot; the largest over one wait), at most half "
        "the passage's width + r_robot + clearance (someone along its edge), so that they pass "
        "the robot on its left with `clearance` to spare",
    )
    reach: float = Field(
        6.0, gt=0, description="wait only for passages within this distance of the robot, m"
    )
    settle: float = Field(
        2.0,
        ge=0,
        description="once the robot is this close to its waiting spot, m, the spot no longer "
        "moves further right within that wait (ours): a unicycle reaches a spot moved sideways "
        "at that range only on an S, and then turns back to face the opening (`doorway` seed "
        "26: the spot moved 0.19 m right with the robot 1.3-1.7 m from it, and it turned by "
        "2.2 rad while waiting)",
    )
    hold: float = Field(
        0.5,
        ge=0,
        description="keep waiting this long after the passage last looked busy, s: one noisy "
        "prediction does not send the robot into the opening",
    )


@dataclass(frozen=True)
class Passage:
    """A gap between two obstacles: its centre (2,), unit axis (2,) across the gap's line (the
    way through, in either direction), width (the gap, m) and depth (its length along the axis,
    m: a wall's thickness for a doorway)."""

    centre: np.ndarray
    axis: np.ndarray
    width: float
    depth: float


def find_passages(world: World, min_width: float, max_width: float) -> list[Passage]:
    """Every gap between two of the world's polygons wider than `min_width` (the robot fits) and
    narrower than `max_width` (nobody passes it inside), m, with nothing else in between."""
    polys = [Polygon(p) for p in world.polygons]
    found: list[Passage] = []
    for i, a in enumerate(polys):
        for j in range(i + 1, len(polys)):
            b = polys[j]
            gap = a.distance(b)
            if not min_width < gap < max_width:
                continue
            # The parts of each obstacle that face the other: their centroids span the gap in the
            # middle of where the two faces overlap (the nearest points alone can be a corner).
            tol = 0.05
            fa = a.intersection(b.buffer(gap + tol)).centroid
            fb = b.intersection(a.buffer(gap + tol)).centroid
            line = LineString([fa, fb])
            if any(k not in (i, j) and line.intersects(p) for k, p in enumerate(polys)):
                continue
            ca, cb = np.array(fa.coords[0]), np.array(fb.coords[0])
            across = (cb - ca) / max(float(np.linalg.norm(cb - ca)), 1e-9)
            axis = np.array([-across[1], across[0]])
            depth = min(
                _extent(a.intersection(b.buffer(gap + tol)), axis),
                _extent(b.intersection(a.buffer(gap + tol)), axis),
            )
            found.append(Passage((ca + cb) / 2.0, axis, float(gap), depth))
    return found


def _extent(geom: BaseGeometry, axis: np.ndarray) -> float:
    s = shapely.get_coordinates(geom) @ axis  # any geometry: a concave face gives several parts
    return float(s.max() - s.min())


class PassageYield:
    """Chooses the goal for each planner step: the robot's own, or the waiting pose in front of
    a passage that someone is predicted to come through towards the robot.

    The passage counts as on the robot's way when the path round obstacles to the goal through
    the passage's centre is at most half its width longer than the shortest one, and the robot
    is in front of it (on the far side from the goal) within `reach`. It is busy while a person's
    predicted position over the horizon lies in it (its width, its depth plus r_robot + r_human
    on each side) and they do not move on through it away from the robot."""

    def __init__(
        self,
        params: PassageParams,
        world: World,
        robot_radius: float,
        human_radius: float,
        dt: float,
    ) -> None:
        self.p, self.world, self.dt = params, world, dt
        self.r, self.rh = robot_radius, human_radius
        margin = robot_radius + human_radius
        self.passages = find_passages(world, 2 * robot_radius + 0.05, 2 * margin + params.clearance)
        self._busy_until = -np.inf
        self._t = 0.0
        self.active: Passage | None = None
        self._poses: dict[tuple[int, float, float, float], np.ndarray] = {}
        self._side = 0.0
        self._pose: np.ndarray | None = None  # this wait's spot, the last one returned

    def reset(self) -> None:
        self._busy_until, self._t, self.active, self._side = -np.inf, 0.0, None, 0.0
        self._pose = None

    def goal(self, state: np.ndarray, goal: np.ndarray, mean: np.ndarray) -> np.ndarray | None:
        """The waiting pose (3,) [x, y, yaw] while a passage on the way is busy, else None.

        state (3,), goal (2,) and mean (H, T, 2) predicted positions, in metres."""
        self._t += self.dt
        p = state[:2]
        if not self.passages or mean.shape[0] == 0:
            return self._held(goal)
        field = geodesic_field(self.world, goal, self.r)
        pts = []
        for ps in self.passages:
            a = ps.axis
            pts += [ps.centre + a * (ps.depth / 2 + 0.3), ps.centre - a * (ps.depth / 2 + 0.3)]
        pts.append(p)
        d = field(torch.as_tensor(np.asarray(pts), dtype=torch.float32)).numpy().astype(float)
        here = d[-1]
        for k, ps in enumerate(self.passages):
            fwd, back = d[2 * k], d[2 * k + 1]
            if abs(fwd - back) < 0.3:
                continue  # the goal is not through it
            a = ps.axis if fwd < back else -ps.axis  # towards the goal's side
            rel = p - ps.centre
            s = float(rel @ a)
            if s > -ps.depth / 2 or np.linalg.norm(rel) > self.p.reach:
                continue  # in it, past it, or far
            via = float(np.linalg.norm(rel)) + min(fwd, back) + ps.depth / 2 + 0.3
            if via > here + ps.width / 2:
                continue  # the way to the goal does not go through it
            need = self._busy(ps, a, mean)
            if need is not None:
                self._busy_until = self._t + self.p.hold
                if self.active is not ps:
                    self._side, self._pose = 0.0, None
                self.active = ps
                settled = self._pose is not None and (
                    float(np.linalg.norm(p - self._pose[:2])) < self.p.settle
                )
                if not settled:
                    self._side = max(self._side, need)
        return self._held(goal)

    def _held(self, goal: np.ndarray) -> np.ndarray | None:
        ps = self.active
        if ps is None or self._t > self._busy_until:
            self.active, self._pose = None, None
            return None
        side = self._side_for(ps)
        key = (id(ps), float(goal[0]), float(goal[1]), round(side, 2))
        if key not in self._poses:
            self._poses[key] = self.waiting_pose(ps, goal, side)
        self._pose = self._poses[key]
        return self._pose

    def _side_for(self, ps: Passage) -> float:
        if self.p.side is not None:
            return self.p.side
        low = self.r + self.rh + self.p.clearance
        return float(np.clip(self._side + low, low, ps.width / 2 + self.r + self.p.clearance))

    def waiting_pose(self, ps: Passage, goal: np.ndarray, side: float) -> np.ndarray:
        """[x, y, yaw] in front of passage `ps` on the side away from `goal`: `back` m in front
        of its face and `side` m to the right of its axis (moved towards the axis while the spot
        is not free), facing the passage's centre."""
        field = geodesic_field(self.world, goal, self.r)
        probe = np.stack((ps.centre + ps.axis, ps.centre - ps.axis))
        d = field(torch.as_tensor(probe, dtype=torch.float32)).numpy()
        a = ps.axis if d[0] < d[1] else -ps.axis
        right = np.array([a[1], -a[0]])
        front = ps.centre - a * (ps.depth / 2 + self.p.back)
        spot = front
        for f in np.linspace(1.0, 0.0, 11):
            cand = front + right * side * f
            sd = float(self.world.sdf(torch.as_tensor(cand[None], dtype=torch.float64))[0])
            if sd >= self.r + self.p.clearance:
                spot = cand
                break
        to = ps.centre - a * ps.depth / 2 - spot
        return np.array([spot[0], spot[1], float(np.arctan2(to[1], to[0]))])

    def _busy(self, ps: Passage, a: np.ndarray, mean: np.ndarray) -> float | None:
        """Someone predicted in the passage (mean (H, T, 2)) and not moving on away from the
        robot through it: how far right of the axis (seen from the robot) they come, m, at
        least 0; None when nobody does."""
        rel = mean - ps.centre
        s = rel @ a  # (H, T) along the way through, positive on the goal's side
        lat = rel @ np.array([-a[1], a[0]])
        inside = (np.abs(s) <= ps.depth / 2 + self.r + self.rh) & (
            np.abs(lat) <= ps.width / 2 + self.rh
        )
        vs = np.diff(s, axis=1, append=s[:, -1:]) / self.dt  # along-axis speed, m/s
        coming = inside & (vs < 0.2)
        if not coming.any():
            return None
        return max(0.0, float((-lat)[coming].max()))
