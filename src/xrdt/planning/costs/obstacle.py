"""Clearance to walls and static obstacles."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class ObstacleParams(TermParams):
    weight: float = Field(50.0, ge=0, description="cost per m² inside the obstacle margin")
    margin: float = Field(0.3, ge=0, description="clearance below which obstacle cost starts, m")
    collision: float = Field(1000.0, ge=0, description="cost per step in contact")


class StaticObstacleCost(CostTerm):
    """Walls and obstacles from the signed distance d of the robot centre:

    clearance c = d − r_robot; cost w · relu(m − c)² inside the margin m, plus J_collision when
    c < 0 (the robot disc overlaps an obstacle).
    """

    name = "obstacle"
    Params = ObstacleParams

    def __init__(self, params: ObstacleParams, ctx: CostContext) -> None:
        if ctx.sdf is None:
            raise ValueError("the obstacle term needs a static world (an SDF)")
        self.p, self.sdf, self.robot_radius = params, ctx.sdf, ctx.robot_radius

    @classmethod
    def build(cls, params: ObstacleParams, ctx: CostContext) -> StaticObstacleCost | None:
        return None if ctx.sdf is None else cls(params, ctx)  # no world: nothing to score

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        clearance = self.sdf(batch.positions) - self.robot_radius
        cost = self.p.weight * (self.p.margin - clearance).clamp_min(0) ** 2
        return cost + self.p.collision * (clearance < 0).to(cost.dtype)
