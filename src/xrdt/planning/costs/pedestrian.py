"""Clearance to people's predicted means."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class PedestrianParams(TermParams):
    weight: float = Field(50.0, ge=0, description="cost per m² inside the pedestrian margin")
    margin: float = Field(0.3, ge=0, description="mean-prediction clearance margin, m")
    collision: float = Field(1000.0, ge=0, description="cost per person and step in contact")


class PedestrianProximityCost(CostTerm):
    """Distance to the predicted mean of each person: clearance c = ‖p − p̂‖ − (r_robot + r_human);
    w · relu(m − c)² summed over people, plus J_collision per person with c < 0, at the steps at
    which the robot moves (`CostContext.rest_speed`, from `risk.passive_safety`): a robot
    holding still is passively safe, and charging
    it for a person predicted to walk through it made it turn round and flee (the loops of
    issue 12), since a constant-velocity prediction does not know that people avoid it."""

    name = "pedestrian"
    Params = PedestrianParams
    batched = True  # everything it reads is per row (ped_distance handles the batch)

    def __init__(self, params: PedestrianParams, ctx: CostContext) -> None:
        self.p, self.safety_radius = params, ctx.safety_radius
        self.rest_speed = ctx.rest_speed

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        if batch.ped_mean.shape[-3] == 0:
            return None
        clearance = batch.ped_distance - self.safety_radius  # (K, T, H)
        cost = self.p.weight * (self.p.margin - clearance).clamp_min(0) ** 2
        cost = cost + self.p.collision * (clearance < 0).to(cost.dtype)
        cost = cost.sum(-1)
        if self.rest_speed is not None:
            cost = cost * (batch.controls[..., 0].abs() > self.rest_speed).to(cost.dtype)
        return cost
