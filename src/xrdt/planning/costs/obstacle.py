"""Clearance to walls and static obstacles."""

from __future__ import annotations

import torch

from xrdt.geometry import SDFGrid
from xrdt.planning.costs.base import CostTerm, RolloutBatch


class StaticObstacleCost(CostTerm):
    """Walls and obstacles from the signed distance d of the robot centre:

    clearance c = d − r_robot; cost w · relu(m − c)² inside the margin m, plus J_collision when
    c < 0 (the robot disc overlaps an obstacle).
    """

    name = "obstacle"

    def __init__(
        self, sdf: SDFGrid, robot_radius: float, weight: float, margin: float, collision: float
    ) -> None:
        self.sdf, self.robot_radius = sdf, robot_radius
        self.weight, self.margin, self.collision = weight, margin, collision

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        clearance = self.sdf(batch.positions) - self.robot_radius
        cost = self.weight * (self.margin - clearance).clamp_min(0) ** 2
        return cost + self.collision * (clearance < 0).to(cost.dtype)
