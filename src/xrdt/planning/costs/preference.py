"""Preferred speed and heading towards the goal."""

from __future__ import annotations

import torch
from pydantic import Field

from xrdt.planning.costs.base import CostContext, CostTerm, RolloutBatch, TermParams


class PreferenceParams(TermParams):
    speed: float = Field(0.0, ge=0, description="stage cost per (m/s)² below the preferred speed")
    preferred_speed: float = Field(1.0, ge=0, description="preferred speed, m/s")
    heading: float = Field(0.2, ge=0, description="stage cost × (1 − cos) of heading to goal")
    reverse: float = Field(
        2.0,
        ge=0,
        description="stage cost per m/s of backward speed: reversing stays a way to back off, "
        "not a way to drive to the goal (Nav2 MPPI's PreferForwardCritic; ours: 2)",
    )
    spin: float = Field(
        2.0,
        ge=0,
        description="stage cost per (rad/s)² of turning away from the goal while slow, × (1 − "
        "|v| / spin_speed)² (ours; cf. Nav2 MPPI's TwirlingCritic)",
    )
    spin_speed: float = Field(
        0.5, gt=0, description="speed, m/s, at and above which turning is not `spin`"
    )
    waiting_spin: float = Field(
        10.0,
        ge=0,
        description="`spin` while the goal is a waiting pose in front of a passage "
        "(planning/passages.py): the robot creeps there while people come out, every sample "
        "costs about the same, and MPPI's average of noisy sequences drifted in heading (a "
        "`doorway` trial swung −0.2 → +0.2 → −0.4 rad on the way, 1.7 rad in all; ours)",
    )
    geodesic: bool = Field(
        True,
        description="with a static world, the bearing to the goal is the direction of the "
        "shortest free path (geometry.GeodesicField.direction), not the straight line: beside a "
        "doorway the goal lies through the doorway, not through its wall (ours)",
    )


class PreferenceCost(CostTerm):
    """Speed and heading preferences while away from the goal.

    speed:   w_v · relu(v_pref·f − v)², f = min(1, distance to goal / 1 m), so the robot may slow
             down on arrival;
    heading: w_h · (1 − cos(yaw − bearing to goal)) · f, the bearing along free space
             (`geodesic`): beside a doorway, the straight line points through its wall, and
             the turn into the opening counted as turning away from the goal;
    reverse: w_r · relu(−v) · f;
    spin:    w_s · (ω (1 − min(1, |v| / v_spin)))² · f when ω turns the robot away from the
             goal's bearing (w_s = `waiting_spin` while the goal is a waiting pose).

    Without the reverse cost a reversing robot that had turned away from the goal (to move aside
    for a person) drove the rest of the way backwards at 0.5 m/s: reaching the goal that way is
    as fast over the 4 s horizon as turning round first. Without the spin cost a disc robot's
    heading wanders while it holds, since no other cost changes when it turns on the spot;
    turning back towards the goal stays free, or a robot that had turned aside could not turn
    back and held there.
    """

    name = "preference"
    Params = PreferenceParams
    batched = True

    def __init__(self, params: PreferenceParams, ctx: CostContext | None = None) -> None:
        self.p = params
        world = ctx.world if ctx is not None and params.geodesic else None
        self.world = world if world is not None and world.polygons else None
        self.clearance = ctx.robot_radius if ctx is not None else 0.0

    def _bearing(self, batch: RolloutBatch) -> torch.Tensor:
        """(2, K, T) unit vectors towards the goal (x and y components): along free space, or
        the straight line."""
        if self.world is None:
            u = batch.to_goal / batch.goal_distance.clamp_min(1e-6)[..., None]
            return torch.stack((u[..., 0], u[..., 1]))
        return batch.along_free_space(self.world, self.clearance)[1]

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        dist = batch.goal_distance
        fade = dist.clamp(max=1.0)
        cost = torch.zeros_like(dist)
        speed, omega = batch.speed_turn
        if self.p.speed > 0:
            short = (self.p.preferred_speed * fade - speed).clamp_min(0)
            cost = cost + self.p.speed * short**2
        cos, sin = batch.heading
        turns = self.p.spin > 0 or self.p.waiting_spin > 0
        if self.p.heading > 0 or turns:
            vx, vy = self._bearing(batch)
        if self.p.heading > 0:
            # (1 − cos(yaw − bearing)) · fade with the fade min(1, dist), with no atan2.
            dot = cos[:, 1:] * vx + sin[:, 1:] * vy
            cost = cost + self.p.heading * fade * (1.0 - dot)
        if turns:
            # sin(bearing − yaw) > 0: the goal is to the left, so ω < 0 turns away from it. The
            # heading before the step decides (yaw at step t is after control t).
            left = cos[:, :-1] * vy - sin[:, :-1] * vx
            away = (omega * left < 0).to(cost.dtype)
            slow = (1.0 - speed.abs() / self.p.spin_speed).clamp_min(0)
            spin: float | torch.Tensor
            if batch.problems > 1:  # per problem: (B K, 1)
                w = batch.per_sample(batch.waiting_b)[:, None]
                spin = torch.where(w, self.p.waiting_spin, self.p.spin).to(cost.dtype)
            else:
                spin = self.p.waiting_spin if batch.waiting else self.p.spin
            cost = cost + spin * away * (omega * slow) ** 2 * fade
        if self.p.reverse > 0:
            cost = cost + self.p.reverse * (-speed).clamp_min(0) * fade
        return cost
