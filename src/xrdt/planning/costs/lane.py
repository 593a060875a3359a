"""Keeping to the right of the free space, as people do in corridors."""

from __future__ import annotations

import math
from typing import Any, Literal

import torch
from pydantic import Field

from xrdt.geometry import geodesic_field, planar_norm
from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class LaneParams(TermParams):
    weight: float = Field(
        10.0, ge=0, description="stage cost per metre of free space beyond `gap` on the right"
    )
    gap: float = Field(0.1, ge=0, description="clearance to the right-hand wall aimed for, m")
    reach: float = Field(
        1.5,
        gt=0,
        description="free space on the right counted at most, m: in open space (a room) the "
        "term is flat and has no say",
    )
    near: float = Field(
        8.0,
        gt=0,
        description="the term applies only while someone is predicted to come within this "
        "distance of the robot, m (Pacchierotti et al.: move right when a person approaches); "
        "otherwise the robot takes the shortest way",
    )
    cross: float = Field(
        2.5,
        gt=0,
        description="someone ahead of the robot who is predicted to cross the line of its "
        "heading within this distance of it also counts as coming, m: a person crossing 2 m "
        "ahead comes barely closer, and with the lane off the robot cut behind them into a T "
        "junction's mouth (issue 12)",
    )
    along: float = Field(
        45.0,
        ge=0,
        le=90,
        description="the lane counts only while the robot is in a corridor "
        "(KeepRightCost.in_corridor): two walls facing each other across its way (the "
        "shortest free path to the goal), at most this many degrees off it. A lane is a "
        "corridor's; in a room the wall behind the robot, or one along its way with open "
        "space on the other side, is none to keep to, and keeping it on the right turned the "
        "robot towards it (issue 12: `room` broke the path bound in 2 of 10 seeds, 1.20x). "
        "90: no corridor test, the lane counts everywhere",
    )
    width: float = Field(
        5.5,
        gt=0,
        description="... and those walls at most this far apart, m: the shipped corridors "
        "(2.0-4.0 m) and the doorway's 5 m hall, not the 6 m room",
    )
    span: float = Field(
        2.0,
        ge=0,
        description="... at the robot's position or this far behind it along its way, m: a "
        "side corridor's mouth (3 m at the T junction) does not end the corridor",
    )
    side: Literal["right", "left"] = Field(
        "right",
        description="the side kept to: right, as people do in right-hand-traffic countries "
        "(and the shipped scenarios' people), or left (the what-if service's `pass_left`)",
    )
    fade: float = Field(
        3.0,
        gt=0,
        description="the weight fades linearly to 0 over this distance to the goal, m, so that a "
        "goal off the lane is reached",
    )


class KeepRightCost(CostTerm):
    """w · f · clip(d(p + n_right (r_robot + gap)), 0, reach) per step, d the signed distance to
    the walls, n_right the unit vector to the robot's right and f = min(1, distance to goal /
    fade), while someone within `near` m is coming (predicted at least 0.5 m closer to the
    robot, or ahead of it and predicted to cross the line of its heading within `cross` m):
    the free space on the robot's right beyond the aimed-for gap.

    A corridor's people keep to their right (`scenarios/corridor.yaml`); a robot that drives in
    the middle meets them head-on, and a unicycle that then moves aside has to turn towards the
    wall while it waits (the loops and hooks of issue 12). Keeping right while driving, as
    socially aware robots do in corridors (Pacchierotti, Christensen & Jensfelt, RO-MAN 2006:
    move to the right early when a person approaches; Kruse et al., RAS 2013, surveys the
    convention), makes the lane change early, at speed and gently. Measured along the robot's
    heading, the term also charges facing a wall (the right then points along the corridor, at
    free space), and it is flat in open space (`reach`). Ours: it is a convention, not a
    constraint, and costs nothing where there is no wall to keep to or nobody to meet: always
    on, it held the robot at a hall's wall in front of the doorway it had to turn towards.
    """

    name = "lane"
    Params = LaneParams
    batched = True

    def __init__(self, params: LaneParams, ctx: CostContext) -> None:
        if ctx.sdf is None:
            raise ValueError("the lane term needs a static world (an SDF)")
        self.p, self.sdf = params, ctx.sdf
        self.offset = ctx.robot_radius + params.gap
        self.world, self.clearance = ctx.world, ctx.robot_radius
        self._sin_along = math.sin(math.radians(params.along))

    @classmethod
    def build(cls, params: LaneParams, ctx: CostContext) -> KeepRightCost | None:
        if ctx.sdf is None or params.weight == 0:
            return None  # no walls: nothing to keep to
        return cls(params, ctx)

    def prepare(self, batch: RolloutBatch) -> dict[Any, Any]:
        return {("lane", "on"): self._gate(batch)}

    def _gate(self, batch: RolloutBatch) -> torch.Tensor | None:
        """(B,) bool: the problems whose robot keeps right now, from the start, the goal and
        the people alone (None: none does)."""
        mean = batch.ped_mean_b  # (B, H, T, 2)
        if mean.shape[1] == 0:
            return None
        # Waiting in front of a passage: the waiting spot is already on the right of the way
        # through; kept to the wall on the way there, the robot arrived from the side and
        # turned by up to 100° into the spot (planning/passages.py).
        if batch.problems == 1 and batch.waiting:
            return None
        # Someone coming closer (predicted at least 0.5 m nearer the robot's position now, or
        # crossing its way ahead within `cross`) and within `near`: a person standing about
        # is no one to keep right for, nor is one walking ahead along the robot's way.
        start = batch.start_b  # (B, 3)
        here = start[:, :2]
        rel = mean[..., :2] - here[:, None, None]
        d = planar_norm(rel)  # (B, H, T)
        d_min = d.amin(2)
        # Crossing the robot's way ahead: the predicted path crosses the line of the robot's
        # heading in front of it, within `cross`.
        c0, s0 = torch.cos(start[:, 2])[:, None, None], torch.sin(start[:, 2])[:, None, None]
        ahead = rel[..., 0] * c0 + rel[..., 1] * s0  # (B, H, T)
        side = rel[..., 1] * c0 - rel[..., 0] * s0
        crosses = ((side * side[..., :1] < 0) & (ahead > 0) & (d < self.p.cross)).any(2)
        passing = crosses & (ahead[..., 0] > 0)
        on = ((d_min < self.p.near) & ((d_min < d[..., 0] - 0.5) | passing)).any(1)  # (B,)
        if batch.problems > 1:
            on = on & ~batch.waiting_b
        if not bool(on.any()):
            return None
        gated = self.world is not None and self.world.polygons and self.p.along < 90.0
        local = torch.as_tensor(batch.local_goal, device=on.device).reshape(-1)
        local = local.expand(batch.problems)
        if gated and batch.problems == 1:
            if not bool(self.corridor(here, batch.goal[None, :2], local)[0]):
                return None
        elif gated:
            rows = on.nonzero(as_tuple=True)[0]
            inside = torch.zeros_like(on)
            inside[rows] = self.corridor(here[rows], batch.goal_b[rows, :2], local[rows])
            on = on & inside
            if not bool(on.any()):
                return None
        return on

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        key = ("lane", "on")
        on = batch.prepared[key] if key in batch.prepared else self._gate(batch)
        if on is None:
            return None
        cos, sin = batch.heading
        right = torch.stack((sin[:, 1:], -cos[:, 1:]), dim=-1)  # (K, T, 2)
        if batch.lane_side is not None:  # per problem (B,), ±1: the side kept to
            sign = batch.lane_side if batch.problems == 1 else batch.per_sample(batch.lane_side)
            right = right * sign.to(right.dtype)[:, None, None]
        elif self.p.side == "left":
            right = -right  # the side kept to
        free = self.sdf(batch.positions + self.offset * right)
        fade = (batch.goal_distance / self.p.fade).clamp(max=1.0)
        cost = self.p.weight * fade * free.clamp(0.0, self.p.reach)
        if batch.problems > 1 and not bool(on.all()):
            cost = cost * batch.per_sample(on)[:, None].to(cost.dtype)
        return cost

    def in_corridor(self, batch: RolloutBatch) -> bool:
        """Whether the robot of an unbatched batch is in a corridor (`corridor`)."""
        local = torch.tensor([bool(batch.local_goal)])
        return bool(self.corridor(batch.states[0, 0, :2][None], batch.goal[:2][None], local)[0])

    def corridor(
        self, here: torch.Tensor, goal: torch.Tensor, local: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(P,) bool for robots at `here` (P, 2) with goals (P, 2): whether each is in a
        corridor: at its position, or `span` m behind it along its way w, a wall on each side
        across w, both running along w (|n · w| ≤ sin `along`, n a wall's normal), at most
        `width` m apart. w is the shortest free path's direction; within `fade` of the goal,
        where that points at the goal rather than along the corridor, it is the nearest wall's
        direction; towards a local goal (`RolloutBatch.local_goal`, `local` (P,) bool), the
        straight line to it."""
        assert self.world is not None
        P = here.shape[0]
        dist = planar_norm(goal - here).tolist()
        straight = [False] * P if local is None else local.tolist()
        far = [i for i, x in enumerate(dist) if x >= self.p.fade and not straight[i]]
        near = [i for i, x in enumerate(dist) if x < self.p.fade]
        way = here.new_empty(P, 2)
        direct = [i for i, x in enumerate(dist) if x >= self.p.fade and straight[i]]
        if direct:
            to = goal[direct] - here[direct]
            way[direct] = to / planar_norm(to).clamp_min(1e-9)[:, None]
        if near:
            n = self.sdf.normal(here[near])
            way[near] = torch.stack((-n[:, 1], n[:, 0]), -1)
        groups: list[tuple[torch.Tensor, list[int]]]
        if len(far) == P and bool((goal == goal[:1]).all()):
            groups = [(goal[0], far)]  # one goal (always so unbatched): no grouping
        else:  # grouped on the host: one pass over the far rows, not a comparison per pair
            by_goal: dict[tuple[float, ...], list[int]] = {}
            for i, key in zip(far, map(tuple, goal[far].tolist()), strict=True):
                by_goal.setdefault(key, []).append(i)
            groups = [(goal[rows[0]], rows) for rows in by_goal.values()]
        for gl, rows in groups:
            field = geodesic_field(
                self.world,
                gl.detach().cpu().numpy(),
                self.clearance,
                device=here.device,
                dtype=here.dtype,
            )
            if len(rows) == P:
                way = field.direction(here)
            else:
                way[rows] = field.direction(here[rows])
        across = torch.stack((way[:, 1], -way[:, 0]), -1)  # the way's right, (P, 2)
        base = torch.stack((here, here - self.p.span * way), 1)  # (P, 2, 2)
        start = base.repeat(1, 2, 1)  # (P, 4, 2): both points, right then left
        ray = torch.cat((across[:, None].expand(P, 2, 2), -across[:, None].expand(P, 2, 2)), 1)
        # March across to the wall on each side (sphere tracing on the signed distance: each
        # step is free by construction; a few steps between parallel walls). A robot whose four
        # rays have all arrived stops marching while the others go on.
        t = torch.zeros(P, 4, dtype=here.dtype, device=here.device)
        going: torch.Tensor | None = None  # (P, 1) once some robot has arrived (None: none has)
        for _ in range(12):
            step = self.sdf(start + t[..., None] * ray).clamp_min(0.0)
            t = t + step if going is None else torch.where(going, t + step, t)
            arrived = ((step < 1e-3) | (t > self.p.width)).all(1, keepdim=True)
            if bool(arrived.all() if going is None else (arrived | ~going).all()):
                break
            if P > 1 and bool(arrived.any()):
                going = ~arrived if going is None else going & ~arrived
        hit = start + t[..., None] * ray
        n_hit = self.sdf.normal(hit.reshape(-1, 2)).reshape(P, 4, 2)
        wall = (self.sdf(hit) < 0.05) & ((n_hit * way[:, None]).sum(-1).abs() <= self._sin_along)
        free = self.sdf(base) > 0  # (P, 2)
        return (free & wall[:, :2] & wall[:, 2:] & (t[:, :2] + t[:, 2:] <= self.p.width)).any(1)
