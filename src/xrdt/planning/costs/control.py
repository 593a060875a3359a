"""Control effort and smoothness."""

from __future__ import annotations

import torch

from xrdt.planning.costs.base import CostTerm, RolloutBatch


class ControlCost(CostTerm):
    """Effort w_v v² + w_ω ω² and smoothness w_s ‖u_t − u_{t−1}‖² per step."""

    name = "control"

    def __init__(self, effort_v: float, effort_omega: float, smoothness: float) -> None:
        self.effort_v, self.effort_omega, self.smoothness = effort_v, effort_omega, smoothness

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        u = batch.controls
        cost = self.effort_v * u[..., 0] ** 2 + self.effort_omega * u[..., 1] ** 2
        if self.smoothness > 0:
            first = batch.previous.reshape(-1, 1, 2).expand(u.shape[0], 1, 2)
            prev = torch.cat((first, u[:, :-1]), dim=1)
            cost = cost + self.smoothness * ((u - prev) ** 2).sum(-1)
        return cost
