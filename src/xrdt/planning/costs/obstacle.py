"""Clearance to walls and static obstacles: a soft margin cost and a hard constraint."""

from __future__ import annotations

import math

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermCost, TermParams


class ObstacleParams(TermParams):
    # 20 rather than 50 since walls are a hard constraint: the soft margin only keeps distance
    # where that is cheap; at 50 it outweighed the progress through a gap the robot fits, and
    # the robot stopped in front of it (ours).
    weight: float = Field(20.0, ge=0, description="cost per m² inside the obstacle margin")
    margin: float = Field(0.3, ge=0, description="clearance below which obstacle cost starts, m")
    collision: float = Field(1000.0, ge=0, description="cost per step in contact")
    hard: bool = Field(
        True,
        description="walls are a hard constraint: a sample whose rollout comes closer than "
        "`hard_margin` is never used; when none is free the robot brakes and holds (ours)",
    )
    hard_margin: float | None = Field(
        None,
        ge=0,
        description="clearance the hard constraint keeps, m; None: derived from the planner's "
        "dt, the robot's top speed, the SDF grid and `actuation_noise` (see wall_margin)",
    )
    hard_horizon: float | None = Field(
        None,
        gt=0,
        description="seconds of each rollout the hard constraint covers; None: derived, twice "
        "the time to execute one step and brake from top speed, 2 (dt + v_max / a_max) (see "
        "hard_window); the soft cost covers the whole horizon",
    )
    actuation_noise: tuple[float, float] = Field(
        (0.02, 0.05),
        description="std of the applied (v, ω) per control step, m/s and rad/s, that the "
        "derived margin covers (the benchmark's actuation noise)",
    )


def hard_window(dt: float, v_max: float, accel_max: float | None) -> float:
    """Seconds of a rollout the hard wall constraint checks: twice dt + v_max / a_max.

    Every step the planner replans from the measured state and always holds a stop sample, so
    the robot stays clear of walls as long as the step it executes and the braking after it are
    clear; checking the whole 4 s horizon instead rejects every sample that curves round an
    obstacle and grazes a wall seconds later, and the robot freezes in front of the obstacle.
    The factor two covers the braking path's curvature and a late replan (ours). Husky, 10 Hz:
    2 (0.1 + 1/3) = 0.87 s. Without an acceleration limit: 2 dt."""
    brake = v_max / accel_max if accel_max else 0.0
    return 2.0 * (dt + brake)


def wall_margin(
    v_max: float, dt: float, sdf_error: float, actuation_noise: tuple[float, float], k: float = 3.0
) -> float:
    """Clearance (m) the hard wall constraint keeps beyond the footprint so that the executed
    motion never touches a wall although only the rollouts' step-end positions are checked.

    Three parts, added because each can occur at once:
    * the hold between checks: the robot moves up to v_max·dt between two checked positions on a
      nearly straight arc, and passing a convex corner the point of closest approach lies
      between them: at most v_max·dt/2 closer than either end;
    * the SDF grid's interpolation error (`SDFGrid.max_error`);
    * actuation noise over the step executed before the next replan: k standard deviations of
      the position error, √((σ_v dt)² + (v_max dt · σ_ω dt / 2)²) (the heading error σ_ω·dt
      grows linearly over the step, turning the travelled v_max·dt sideways by half of it on
      average). Later steps are replanned from the measured state, so the error does not
      accumulate over the horizon.
    For the Husky at 10 Hz with the benchmark's noise (0.02 m/s, 0.05 rad/s) and a 2 cm grid:
    0.050 + 0.014 + 0.006 = 0.070 m."""
    sv, sw = actuation_noise
    noise = k * math.hypot(sv * dt, v_max * dt * sw * dt / 2)
    return v_max * dt / 2 + sdf_error + noise


class StaticObstacleCost(CostTerm):
    """Walls and obstacles from the signed distance d of the robot centre:

    clearance c = d − r_robot; cost w · relu(m − c)² inside the margin m, plus J_collision when
    c < 0 (the robot disc overlaps an obstacle). With `hard`, a rollout with c < hard_margin at
    any step is infeasible (`TermCost.infeasible`), which the planner never averages in (from
    inside the margin: any step closer than now).
    """

    name = "obstacle"
    Params = ObstacleParams
    batched = True

    def __init__(self, params: ObstacleParams, ctx: CostContext) -> None:
        if ctx.sdf is None:
            raise ValueError("the obstacle term needs a static world (an SDF)")
        self.p, self.sdf, self.robot_radius = params, ctx.sdf, ctx.robot_radius
        if params.hard_margin is not None:
            self.hard_margin = params.hard_margin
        else:
            self.hard_margin = wall_margin(
                ctx.v_max, ctx.dt, self.sdf.max_error, params.actuation_noise
            )
        seconds = params.hard_horizon or hard_window(ctx.dt, ctx.v_max, ctx.accel_max)
        self.hard_steps = max(1, math.ceil(seconds / ctx.dt - 1e-9))

    @classmethod
    def build(cls, params: ObstacleParams, ctx: CostContext) -> StaticObstacleCost | None:
        return None if ctx.sdf is None else cls(params, ctx)  # no world: nothing to score

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        clearance = self.sdf(batch.positions) - self.robot_radius
        cost = self.p.weight * (self.p.margin - clearance).clamp_min(0) ** 2
        cost = cost + self.p.collision * (clearance < 0).to(cost.dtype)
        infeasible = None
        if self.p.hard:
            # A robot already inside the margin (pushed there by noise) may stay or move out but
            # not closer: the bound is the smaller of the margin and its clearance now, in
            # double and on the device (no host sync), so that a batch and one problem decide
            # alike.
            now = self.sdf(batch.start_b[:, :2]).double() - self.robot_radius - 1e-3  # (B,)
            bound = now.clamp(max=self.hard_margin).to(clearance.dtype)[:, None]
            if batch.problems > 1:
                bound = batch.per_sample(bound)  # (B K, 1)
            infeasible = (clearance[:, : self.hard_steps] < bound).any(-1)
        return TermCost(cost, None, infeasible=infeasible)

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        stage = self.evaluate(batch).stage
        assert stage is not None
        return stage
