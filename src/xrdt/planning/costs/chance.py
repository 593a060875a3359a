"""The chance constraint as a cost (HA-MPPI hard penalty, DRA-MPPI soft + hard)."""

from __future__ import annotations

from typing import Any

import torch

from xrdt.geometry import planar_norm
from xrdt.planning.costs.base import CostTerm, RolloutBatch, TermCost
from xrdt.planning.risk import RiskEvaluator, RiskResult


class ChanceConstraintCost(CostTerm):
    """The chance constraint as a cost.

    mode "hard" (HA-MPPI, Algorithm 1): J_penalty for every (step, person) with P_safety < 1 − σ.
    mode "soft+hard" (DRA-MPPI): ω_soft · P̂_joint + ω_hard · 1[P̂_joint > σ] per step.
    `evaluate` returns the risk evaluation with the stage cost.

    `rest_speed` (m/s, None: off) makes the constraint *passive* (Bouraine, Fraichard & Salhi,
    Autonomous Robots 2012: a passively safe robot is at rest whenever a collision happens): a
    step at which the robot's applied speed is at most this counts as no violation. Without it,
    when a person walks straight at a robot that has already moved aside (the constant-velocity
    prediction cannot know that people avoid it), holding still violates the constraint and the
    only samples that satisfy it turn round and flee, which is the loop the robot drove while
    waiting; with it, holding at the side is always admissible. Exempting only the first
    1.5 s (so that a long hold still violates and the fallback ranks samples by near-term
    violations) made the robot back off again in the corridors (ours; see README).

    `retreat` (hard mode only) extends that to moving away from a person the robot already
    stands too close to (`_leaving`): holding keeps that violation, so without it a robot next
    to a person who waits for it can only hold, and both wait (the room's door, issue 12). And
    once such a person's predicted position at the first step is inside the collision distance
    of where the robot stands, holding counts as a violation for them: avoidance has not kept
    them away (the room, seed 9: a person walking to a via point the robot stood on brushed
    past it at rest at 0.80–0.83 m for 3 s and touched it). Counting holding for every person
    the robot stands too close to (P > σ at the first step) made it back off from people
    passing at 0.85–0.95 m: 8 timeouts in 30 `room` trials.
    """

    name = "chance"
    batched = True

    def __init__(
        self,
        evaluator: RiskEvaluator,
        safety_radius: float,
        sigma: float,
        mode: str = "hard",
        penalty: float = 1000.0,
        soft_weight: float = 100.0,
        hard_weight: float = 1000.0,
        steps: int | None = None,
        rest_speed: float | None = None,
        retreat: bool = False,
    ) -> None:
        if mode not in ("hard", "soft+hard"):
            raise ValueError(f"mode must be 'hard' or 'soft+hard', got {mode!r}")
        self.evaluator, self.safety_radius, self.sigma, self.mode = (
            evaluator,
            safety_radius,
            sigma,
            mode,
        )
        self.penalty, self.soft_weight, self.hard_weight = penalty, soft_weight, hard_weight
        self.steps = steps  # enforce over the first `steps` steps only (None: all)
        self.rest_speed = rest_speed
        self.retreat = retreat and mode == "hard"
        self._counted: tuple[RiskResult, torch.Tensor] | None = None

    @staticmethod
    def _leaving(
        batch: RolloutBatch, M: int, close: torch.Tensor, rest_speed: float
    ) -> torch.Tensor:
        """(K, M, H) steps at which the robot moves away from a person it is already too close
        to (`close` (B, H): every sample violates the constraint for them at the first step, so
        no control avoids it — a violation the robot inherits from where it stands, which
        holding keeps): it moves (speed > `rest_speed`) and its velocity has no component
        towards their predicted mean."""
        cos, sin = batch.heading
        v = batch.speed_turn[0][:, :M]
        # By component, (B, K, M, H): products over a last dimension of 2 are slow on CPU.
        vx = batch.split(v * cos[:, 1 : M + 1])[..., None]
        vy = batch.split(v * sin[:, 1 : M + 1])[..., None]
        mean = batch.ped_mean_b[:, :, :M]  # (B, H, M, 2)
        mx, my = mean[..., 0].transpose(1, 2)[:, None], mean[..., 1].transpose(1, 2)[:, None]
        pos = batch.positions[:, :M]
        px, py = batch.split(pos[..., 0])[..., None], batch.split(pos[..., 1])[..., None]
        away = batch.merge((mx - px) * vx + (my - py) * vy) <= 0  # (K, M, H)
        return away & (v.abs() > rest_speed)[..., None] & batch.per_sample(close)[:, None]

    def violations(self, result: RiskResult) -> torch.Tensor:
        """(K, T) count of violated constraints per step under this term's mode (int32)."""
        if self._counted is not None and self._counted[0] is result:
            return self._counted[1]  # the planner asks again for the result it just costed
        if self.mode == "hard":
            # An int32 count: the default int64 sum of a bool tensor first copies it to int64,
            # 2x slower over (K, T, H).
            return result.violation.sum(-1, dtype=torch.int32)
        assert result.joint is not None
        return (result.joint > self.sigma).to(torch.int32)

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        return self.evaluate(batch).stage

    def prepare(self, batch: RolloutBatch) -> dict[Any, Any]:
        """The critical distances d* of the step's isotropic Σ (analytic evaluator, decisions
        only): they depend on Σ alone, so scoring compares distances with them."""
        cov = batch.ped_cov_b
        critical_of = getattr(self.evaluator, "critical_of", None)
        if (
            cov is None
            or critical_of is None
            or self.mode != "hard"
            or not batch.prepared.get("isotropic")
        ):
            return {}
        T = batch.positions.shape[1]
        M = T if self.steps is None else min(T, self.steps)
        return {("chance", "critical", M): critical_of(cov[:, :, :M], self.safety_radius,
                                                       self.sigma)}  # fmt: skip

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        if batch.ped_mean.shape[-3] == 0:
            return TermCost(None, None)
        T = batch.positions.shape[1]
        M = T if self.steps is None else min(T, self.steps)
        cov = batch.ped_cov_b
        res = self.evaluator.evaluate_batch(
            batch.split(batch.positions[:, :M]),
            batch.ped_mean_b[:, :, :M],
            None if cov is None else cov[:, :, :M],
            self.safety_radius,
            self.sigma,
            need_probability=self.mode != "hard",
            distance=batch.split(batch.ped_distance[:, :M]),
            isotropic=batch.prepared.get("isotropic"),
            critical=batch.prepared.get(("chance", "critical", M)),
        )
        res = RiskResult(
            None if res.probability is None else batch.merge(res.probability),
            batch.merge(res.violation),
            None if res.joint is None else batch.merge(res.joint),
        )
        if self.rest_speed is not None:
            moving = batch.controls[:, :M, 0].abs() > self.rest_speed  # (K, M)
            counts = moving[..., None]  # (K, M, 1)
            close = batch.split(res.violation[:, 0]).all(1) if self.retreat else None  # (B, H)
            # Under torch.compile both branches are one graph (no host sync): the terms below are
            # all False where nobody is that close, so the result is the same either way.
            if close is not None and (torch.compiler.is_compiling() or bool(close.any())):
                # Holding counts for a person predicted inside the collision distance of where
                # the robot stands: avoidance has not kept them away, so being at rest does not
                # make the step safe; moving away does.
                here = batch.start_b[:, :2]
                gap = planar_norm(batch.ped_mean_b[:, :, 0] - here[:, None])  # (B, H)
                touching = batch.per_sample(close & (gap < self.safety_radius))[:, None]
                counts = (counts | touching) & ~self._leaving(batch, M, close, self.rest_speed)
            res = RiskResult(
                res.probability,
                res.violation & counts,
                None if res.joint is None else res.joint * moving.to(res.joint.dtype),
            )
        if self.mode == "hard":
            self._counted = None
            count = self.violations(res)
            self._counted = (res, count)
            stage = self.penalty * count.to(batch.states.dtype)
        else:
            assert res.joint is not None
            joint = res.joint
            stage = self.soft_weight * joint + self.hard_weight * (joint > self.sigma).to(
                joint.dtype
            )
        if M < T:
            stage = torch.cat((stage, stage.new_zeros(stage.shape[0], T - M)), dim=1)
        return TermCost(stage, None, res)
