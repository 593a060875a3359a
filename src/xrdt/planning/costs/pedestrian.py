"""Clearance to people's predicted means."""

from __future__ import annotations

import torch

from xrdt.planning.costs.base import CostTerm, RolloutBatch


class PedestrianProximityCost(CostTerm):
    """Distance to the predicted mean of each person: clearance c = ‖p − p̂‖ − (r_robot + r_human);
    w · relu(m − c)² summed over people, plus J_collision per person with c < 0."""

    name = "pedestrian"

    def __init__(
        self, safety_radius: float, weight: float, margin: float, collision: float
    ) -> None:
        self.safety_radius = safety_radius
        self.weight, self.margin, self.collision = weight, margin, collision

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        if batch.ped_mean.shape[0] == 0:
            return None
        clearance = batch.ped_distance - self.safety_radius  # (K, T, H)
        cost = self.weight * (self.margin - clearance).clamp_min(0) ** 2
        cost = cost + self.collision * (clearance < 0).to(cost.dtype)
        return cost.sum(-1)
