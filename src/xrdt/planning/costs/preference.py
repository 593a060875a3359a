"""Preferred speed and heading towards the goal."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class PreferenceParams(TermParams):
    speed: float = Field(0.0, ge=0, description="stage cost per (m/s)² below the preferred speed")
    preferred_speed: float = Field(1.0, ge=0, description="preferred speed, m/s")
    heading: float = Field(0.2, ge=0, description="stage cost × (1 − cos) of heading to goal")


class PreferenceCost(CostTerm):
    """Speed and heading preferences while away from the goal.

    speed:   w_v · relu(v_pref·f − v)², f = min(1, distance to goal / 1 m), so the robot may slow
             down on arrival;
    heading: w_h · (1 − cos(yaw − bearing to goal)) · f.
    """

    name = "preference"
    Params = PreferenceParams

    def __init__(self, params: PreferenceParams, ctx: CostContext | None = None) -> None:
        self.p = params

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        dist = batch.goal_distance
        fade = dist.clamp(max=1.0)
        cost = torch.zeros_like(dist)
        if self.p.speed > 0:
            short = (self.p.preferred_speed * fade - batch.controls[..., 0]).clamp_min(0)
            cost = cost + self.p.speed * short**2
        if self.p.heading > 0:
            # 1 − cos(yaw − bearing) = 1 − (cos yaw, sin yaw)·(goal − p)/‖goal − p‖; times the
            # fade min(1, dist) this is 1·fade − dot/max(dist, 1), with no atan2.
            yaw = batch.states[:, 1:, 2]
            v = batch.to_goal
            dot = torch.cos(yaw) * v[..., 0] + torch.sin(yaw) * v[..., 1]
            cost = cost + self.p.heading * (fade - dot / dist.clamp_min(1.0))
        return cost
