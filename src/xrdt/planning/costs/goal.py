"""Distance to the goal, per step and at the end, and the terminal yaw."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class GoalParams(TermParams):
    weight: float = Field(1.0, ge=0, description="stage cost per metre to the goal, per step")
    terminal_weight: float = Field(10.0, ge=0, description="terminal cost per metre to the goal")
    yaw_weight: float = Field(
        20.0,
        ge=0,
        description="terminal cost × (1 − cos Δyaw) when the goal has a yaw (a (3,) goal)",
    )


class GoalCost(CostTerm):
    """w · ‖p_t − g‖ per step, w_T · ‖p_N − g‖ + w_yaw · (1 − cos(yaw_N − yaw_g)) at the end."""

    name = "goal"
    Params = GoalParams

    def __init__(self, params: GoalParams, ctx: CostContext | None = None) -> None:
        self.p = params

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        return self.p.weight * batch.goal_distance

    def terminal(self, batch: RolloutBatch) -> torch.Tensor:
        end = batch.states[:, -1]
        cost = self.p.terminal_weight * torch.linalg.vector_norm(
            end[:, :2] - batch.goal[:2], dim=-1
        )
        if self.p.yaw_weight > 0 and batch.has_goal_yaw:
            cost = cost + self.p.yaw_weight * (1.0 - torch.cos(end[:, 2] - batch.goal[2]))
        return cost
