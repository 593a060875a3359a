"""Distance to the goal, per step and at the end, and the terminal yaw."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.geometry import planar_norm
from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class GoalParams(TermParams):
    weight: float = Field(1.0, ge=0, description="stage cost per metre to the goal, per step")
    terminal_weight: float = Field(10.0, ge=0, description="terminal cost per metre to the goal")
    yaw_weight: float = Field(
        20.0,
        ge=0,
        description="terminal cost × (1 − cos Δyaw) when the goal has a yaw (a (3,) goal)",
    )
    geodesic: bool = Field(
        True,
        description="with a static world, measure the distance to the goal along the shortest "
        "free path round obstacles (geometry.GeodesicField) instead of the straight line, so "
        "that the cost has no local minimum in front of an obstacle (ours)",
    )


class GoalCost(CostTerm):
    """w · D(p_t) per step, w_T · D(p_N) + w_yaw · (1 − cos(yaw_N − yaw_g)) at the end, with D the
    distance to the goal: along free space round the world's obstacles (`geodesic`, the field
    built once per goal) or ‖p − g‖."""

    name = "goal"
    Params = GoalParams
    batched = True

    def __init__(self, params: GoalParams, ctx: CostContext | None = None) -> None:
        self.p = params
        self.world = ctx.world if ctx is not None and params.geodesic else None
        self.clearance = ctx.robot_radius if ctx is not None else 0.0

    @staticmethod
    def _straight(batch: RolloutBatch, points: torch.Tensor) -> torch.Tensor:
        """Straight-line distance (S, ...) to each row's goal of points (S, ..., 2)."""
        if batch.problems == 1:
            return planar_norm(points - batch.goal[:2])
        g = batch.per_sample(batch.goal[:, :2]).reshape(-1, *([1] * (points.dim() - 2)), 2)
        return planar_norm(points - g)

    def _distance(self, batch: RolloutBatch, points: torch.Tensor) -> torch.Tensor:
        """Distance (S, ...) to the goal of points (S, ..., 2), S the batch's rows."""
        if self.world is None or not self.world.polygons:
            return self._straight(batch, points)
        out: torch.Tensor | None = None
        for goal, rows in batch.goal_groups():
            if goal is None:  # local goals: straight lines
                d = self._straight(batch, points)
                d = d if rows is None else d[rows]
            else:
                f = batch.geodesic(self.world, goal, self.clearance)
                d = f(points if rows is None else points[rows])
            if rows is None:
                return d
            if out is None:
                out = points.new_empty(points.shape[:-1])
            out[rows] = d
        assert out is not None
        return out

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        if self.world is None or not self.world.polygons or batch.local_goal is True:
            return self.p.weight * batch.goal_distance
        return self.p.weight * batch.along_free_space(self.world, self.clearance)[0]

    def terminal(self, batch: RolloutBatch) -> torch.Tensor:
        end = batch.states[:, -1]
        cost = self.p.terminal_weight * self._distance(batch, end[:, :2])
        if self.p.yaw_weight > 0 and batch.problems > 1:
            # Per problem: a goal without a yaw has NaN there, and costs nothing for it.
            yaw = batch.per_sample(batch.goal[:, 2])
            turn = self.p.yaw_weight * (1.0 - torch.cos(end[:, 2] - yaw))
            cost = cost + torch.nan_to_num(turn, nan=0.0)
        elif self.p.yaw_weight > 0 and batch.has_goal_yaw:
            cost = cost + self.p.yaw_weight * (1.0 - torch.cos(end[:, 2] - batch.goal[2]))
        return cost
