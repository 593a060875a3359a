"""Keeping to the right of the free space, as people do in corridors."""

from __future__ import annotations

import math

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

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        mean = batch.ped_mean
        if mean.shape[0] == 0 or batch.waiting:
            # Waiting in front of a passage: the waiting spot is already on the right of the way
            # through; kept to the wall on the way there, the robot arrived from the side and
            # turned by up to 100° into the spot (planning/passages.py).
            return None
        # Someone coming closer (predicted at least 0.5 m nearer the robot's position now, or
        # crossing its way ahead within `cross`) and within `near`: a person standing about
        # is no one to keep right for, nor is one walking ahead along the robot's way.
        here = batch.states[0, 0, :2]
        rel = mean[..., :2] - here
        d = planar_norm(rel)  # (H, T)
        d_min = d.amin(1)
        # Crossing the robot's way ahead: the predicted path crosses the line of the robot's
        # heading in front of it, within `cross`.
        yaw0 = batch.states[0, 0, 2]
        ahead = rel[..., 0] * torch.cos(yaw0) + rel[..., 1] * torch.sin(yaw0)  # (H, T)
        side = rel[..., 1] * torch.cos(yaw0) - rel[..., 0] * torch.sin(yaw0)
        crosses = ((side * side[:, :1] < 0) & (ahead > 0) & (d < self.p.cross)).any(1)
        passing = crosses & (ahead[:, 0] > 0)
        coming = (d_min < self.p.near) & ((d_min < d[:, 0] - 0.5) | passing)
        if not bool(coming.any()):
            return None
        gated = self.world is not None and self.world.polygons and self.p.along < 90.0
        if gated and not self.in_corridor(batch):
            return None
        cos, sin = batch.heading
        right = torch.stack((sin[:, 1:], -cos[:, 1:]), dim=-1)  # (K, T, 2)
        free = self.sdf(batch.positions + self.offset * right)
        fade = (batch.goal_distance / self.p.fade).clamp(max=1.0)
        return self.p.weight * fade * free.clamp(0.0, self.p.reach)

    def in_corridor(self, batch: RolloutBatch) -> bool:
        """Whether the robot is in a corridor: at its position, or `span` m behind it along its
        way w, a wall on each side across w, both running along w (|n · w| ≤
        sin `along`, n a wall's normal), at most `width` m apart. w is the shortest free path's
        direction; within `fade` of the goal, where that points at the goal rather than along
        the corridor, it is the nearest wall's direction."""
        assert self.world is not None
        here = batch.states[0, 0, :2]
        goal = batch.goal[:2]
        if float(planar_norm(goal - here)) < self.p.fade:
            n = self.sdf.normal(here[None])[0]
            way = torch.stack((-n[1], n[0]))
        else:
            way = geodesic_field(
                self.world,
                goal.detach().cpu().numpy(),
                self.clearance,
                device=here.device,
                dtype=here.dtype,
            ).direction(here[None])[0]
        across = torch.stack((way[1], -way[0]))  # the way's right
        base = torch.stack((here, here - self.p.span * way))  # (2, 2)
        start = base.repeat(2, 1)  # (4, 2): both points, right then left
        ray = torch.cat((across.expand(2, 2), -across.expand(2, 2)))
        # March across to the wall on each side (sphere tracing on the signed distance: each
        # step is free by construction; a few steps between parallel walls).
        t = torch.zeros(4, dtype=here.dtype, device=here.device)
        for _ in range(12):
            step = self.sdf(start + t[:, None] * ray).clamp_min(0.0)
            t = t + step
            if bool(((step < 1e-3) | (t > self.p.width)).all()):
                break
        hit = start + t[:, None] * ray
        n = self.sdf.normal(hit)
        wall = (self.sdf(hit) < 0.05) & ((n @ way).abs() <= self._sin_along)  # (4,)
        free = self.sdf(base) > 0
        ok = free & wall[:2] & wall[2:] & (t[:2] + t[2:] <= self.p.width)
        return bool(ok.any())
