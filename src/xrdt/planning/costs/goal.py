"""Distance to the goal, per step and at the end, and the terminal yaw."""

from __future__ import annotations

import torch

from xrdt.planning.costs.base import CostTerm, RolloutBatch


class GoalCost(CostTerm):
    """w · ‖p_t − g‖ per step, w_T · ‖p_N − g‖ + w_yaw · (1 − cos(yaw_N − yaw_g)) at the end."""

    name = "goal"

    def __init__(self, weight: float, terminal_weight: float, yaw_weight: float) -> None:
        self.weight, self.terminal_weight, self.yaw_weight = weight, terminal_weight, yaw_weight

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        return self.weight * batch.goal_distance

    def terminal(self, batch: RolloutBatch) -> torch.Tensor:
        end = batch.states[:, -1]
        cost = self.terminal_weight * torch.linalg.vector_norm(end[:, :2] - batch.goal[:2], dim=-1)
        if self.yaw_weight > 0 and batch.has_goal_yaw:
            cost = cost + self.yaw_weight * (1.0 - torch.cos(end[:, 2] - batch.goal[2]))
        return cost
