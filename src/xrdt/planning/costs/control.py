"""Control effort and smoothness."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class ControlParams(TermParams):
    effort_v: float = Field(0.0, ge=0, description="stage cost per (m/s)² of forward speed")
    effort_omega: float = Field(0.05, ge=0, description="stage cost per (rad/s)² of yaw rate")
    smoothness: float = Field(0.5, ge=0, description="stage cost per squared control change")


class ControlCost(CostTerm):
    """Effort w_v v² + w_ω ω² and smoothness w_s ‖u_t − u_{t−1}‖² per step."""

    name = "control"
    Params = ControlParams
    batched = True

    def __init__(self, params: ControlParams, ctx: CostContext | None = None) -> None:
        self.p = params

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        u, p = batch.controls, self.p
        v, w = batch.speed_turn
        cost = p.effort_v * v * v + p.effort_omega * w * w
        if p.smoothness > 0:
            # by component: a sum over a last dimension of 2 is slow on CPU (`positions`)
            first = batch.previous.reshape(-1, 2).expand(u.shape[0], 2)
            dv = v - torch.cat((first[:, :1], v[:, :-1]), dim=1)
            dw = w - torch.cat((first[:, 1:], w[:, :-1]), dim=1)
            cost = cost + p.smoothness * (dv * dv + dw * dw)
        return cost
