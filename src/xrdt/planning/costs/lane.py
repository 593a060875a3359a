"""Keeping to the right of the free space, as people do in corridors."""

from __future__ import annotations

import torch
from pydantic import Field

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
        d = torch.linalg.vector_norm(rel, dim=-1)  # (H, T)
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
        yaw = batch.states[:, 1:, 2]
        right = torch.stack((torch.sin(yaw), -torch.cos(yaw)), dim=-1)  # (K, T, 2)
        free = self.sdf(batch.positions + self.offset * right)
        fade = (batch.goal_distance / self.p.fade).clamp(max=1.0)
        return self.p.weight * fade * free.clamp(0.0, self.p.reach)
