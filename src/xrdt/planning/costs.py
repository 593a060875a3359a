"""Cost terms of the MPPI objective, as composable weighted functions of a rollout batch.

Each term returns a stage cost (K, T) for the T steps in the batch and/or a terminal cost (K,).
Stage costs are evaluated at the states reached after each control, so a batch with T = 1 (one
step, as pytorch_mppi calls its running cost) gives the same numbers as that step of a full batch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import torch

from xrdt.geometry import SDFGrid
from xrdt.planning.config import CostWeights
from xrdt.planning.risk import RiskEvaluator, RiskResult
from xrdt.registry import Registry


@dataclass
class RolloutBatch:
    """What cost terms see.

    states:   (K, T+1, 3) states; index 0 is the state before the first control.
    controls: (K, T, 2) applied controls (after limits).
    previous: (2,) or (K, 2) control applied just before controls[:, 0].
    goal:     (3,) goal [x, y, yaw]; yaw is NaN when the goal has none.
    ped_mean: (H, T, 2) predicted positions at the T steps, ped_cov: (H, T, 2, 2) or None.
    """

    states: torch.Tensor
    controls: torch.Tensor
    previous: torch.Tensor
    goal: torch.Tensor
    ped_mean: torch.Tensor
    ped_cov: torch.Tensor | None
    dt: float
    has_goal_yaw: bool = False

    @property
    def positions(self) -> torch.Tensor:
        """(K, T, 2) positions after each control."""
        return self.states[:, 1:, :2]

    # Quantities several terms need are computed once per batch.
    @cached_property
    def to_goal(self) -> torch.Tensor:
        """(K, T, 2) vector from each position to the goal."""
        return self.goal[:2] - self.positions

    @cached_property
    def goal_distance(self) -> torch.Tensor:
        """(K, T) distance to the goal, m."""
        v = self.to_goal
        return torch.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])

    @cached_property
    def ped_distance(self) -> torch.Tensor:
        """(K, T, H) centre distance to each person's predicted mean, m."""
        pos = self.positions
        mx = self.ped_mean[..., 0].transpose(0, 1)[None]  # (1, T, H)
        my = self.ped_mean[..., 1].transpose(0, 1)[None]
        dx = pos[..., 0:1] - mx
        dy = pos[..., 1:2] - my
        return torch.sqrt(dx * dx + dy * dy)


@dataclass
class TermCost:
    """What one term costs a batch: stage (K, T) and terminal (K,) parts (None: none), and for
    the chance constraint the risk evaluation behind its stage cost."""

    stage: torch.Tensor | None
    terminal: torch.Tensor | None
    risk: RiskResult | None = None


class CostTerm:
    """A weighted cost term, registered by `name`. Subclasses implement `stage` and/or
    `terminal`; `evaluate` returns both (and anything else a term measures)."""

    name: str = "term"

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def terminal(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        return TermCost(self.stage(batch), self.terminal(batch))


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


class PreferenceCost(CostTerm):
    """Speed and heading preferences while away from the goal.

    speed:   w_v · relu(v_pref·f − v)², f = min(1, distance to goal / 1 m), so the robot may slow
             down on arrival;
    heading: w_h · (1 − cos(yaw − bearing to goal)) · f.
    """

    name = "preference"

    def __init__(self, speed: float, preferred_speed: float, heading: float) -> None:
        self.speed, self.preferred_speed, self.heading = speed, preferred_speed, heading

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        dist = batch.goal_distance
        fade = dist.clamp(max=1.0)
        cost = torch.zeros_like(dist)
        if self.speed > 0:
            short = (self.preferred_speed * fade - batch.controls[..., 0]).clamp_min(0)
            cost = cost + self.speed * short**2
        if self.heading > 0:
            # 1 − cos(yaw − bearing) = 1 − (cos yaw, sin yaw)·(goal − p)/‖goal − p‖; times the
            # fade min(1, dist) this is 1·fade − dot/max(dist, 1), with no atan2.
            yaw = batch.states[:, 1:, 2]
            v = batch.to_goal
            dot = torch.cos(yaw) * v[..., 0] + torch.sin(yaw) * v[..., 1]
            cost = cost + self.heading * (fade - dot / dist.clamp_min(1.0))
        return cost


class StaticObstacleCost(CostTerm):
    """Walls and obstacles from the signed distance d of the robot centre:

    clearance c = d − r_robot; cost w · relu(m − c)² inside the margin m, plus J_collision when
    c < 0 (the robot disc overlaps an obstacle).
    """

    name = "obstacle"

    def __init__(
        self, sdf: SDFGrid, robot_radius: float, weight: float, margin: float, collision: float
    ) -> None:
        self.sdf, self.robot_radius = sdf, robot_radius
        self.weight, self.margin, self.collision = weight, margin, collision

    def stage(self, batch: RolloutBatch) -> torch.Tensor:
        clearance = self.sdf(batch.positions) - self.robot_radius
        cost = self.weight * (self.margin - clearance).clamp_min(0) ** 2
        return cost + self.collision * (clearance < 0).to(cost.dtype)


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


class ChanceConstraintCost(CostTerm):
    """The chance constraint as a cost.

    mode "hard" (HA-MPPI, Algorithm 1): J_penalty for every (step, person) with P_safety < 1 − σ.
    mode "soft+hard" (DRA-MPPI): ω_soft · P̂_joint + ω_hard · 1[P̂_joint > σ] per step.
    `evaluate` returns the risk evaluation with the stage cost.
    """

    name = "chance"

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

    def violations(self, result: RiskResult) -> torch.Tensor:
        """(K, T) count of violated constraints per step under this term's mode."""
        if self.mode == "hard":
            return result.violation.sum(-1)
        assert result.joint is not None
        return (result.joint > self.sigma).to(torch.int64)

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        return self.evaluate(batch).stage

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        if batch.ped_mean.shape[0] == 0:
            return TermCost(None, None)
        T = batch.positions.shape[1]
        M = T if self.steps is None else min(T, self.steps)
        res = self.evaluator.evaluate(
            batch.positions[:, :M],
            batch.ped_mean[:, :M],
            None if batch.ped_cov is None else batch.ped_cov[:, :M],
            self.safety_radius,
            self.sigma,
            need_probability=self.mode != "hard",
            distance=batch.ped_distance[:, :M],
        )
        if self.mode == "hard":
            stage = self.penalty * res.violation.sum(-1).to(batch.states.dtype)
        else:
            assert res.joint is not None
            joint = res.joint
            stage = self.soft_weight * joint + self.hard_weight * (joint > self.sigma).to(
                joint.dtype
            )
        if M < T:
            stage = torch.cat((stage, stage.new_zeros(stage.shape[0], T - M)), dim=1)
        return TermCost(stage, None, res)


@dataclass(frozen=True)
class CostContext:
    """What a cost term is built from: the weights, the static world's SDF (None: no
    obstacles) and the robot's radius and the robot + human collision radius (m)."""

    weights: CostWeights
    sdf: SDFGrid | None
    robot_radius: float
    safety_radius: float


def _obstacle(c: CostContext) -> CostTerm | None:
    if c.sdf is None:
        return None  # no static world: the term has nothing to score
    w = c.weights
    return StaticObstacleCost(c.sdf, c.robot_radius, w.obstacle, w.obstacle_margin, w.collision)


# The terms `MPPIConfig.costs` can name, in their default order; a new term is a CostTerm
# subclass plus one line here (the chance constraint is added by the planner, not named).
COST_TERMS: Registry[Callable[[CostContext], CostTerm | None]] = Registry("cost term")
COST_TERMS.register(
    "goal",
    lambda c: GoalCost(c.weights.goal, c.weights.goal_terminal, c.weights.goal_yaw_terminal),
    "distance to the goal per step and at the end, terminal yaw",
)
COST_TERMS.register(
    "control",
    lambda c: ControlCost(c.weights.effort_v, c.weights.effort_omega, c.weights.smoothness),
    "effort and smoothness",
)
COST_TERMS.register(
    "preference",
    lambda c: PreferenceCost(c.weights.speed, c.weights.preferred_speed, c.weights.heading),
    "preferred speed and heading to the goal",
)
COST_TERMS.register(
    "pedestrian",
    lambda c: PedestrianProximityCost(
        c.safety_radius, c.weights.pedestrian, c.weights.pedestrian_margin, c.weights.collision
    ),
    "clearance to people's predicted means",
)
COST_TERMS.register("obstacle", _obstacle, "clearance to walls and obstacles")


def default_cost_terms(
    weights: CostWeights,
    *,
    sdf: SDFGrid | None,
    robot_radius: float,
    safety_radius: float,
    names: Sequence[str] | None = None,
) -> list[CostTerm]:
    """The named cost terms (default: all of COST_TERMS, in order); the chance constraint is
    added per planner."""
    ctx = CostContext(weights, sdf, robot_radius, safety_radius)
    terms = [COST_TERMS.get(n)(ctx) for n in (COST_TERMS.names() if names is None else names)]
    return [t for t in terms if t is not None]


@dataclass
class CostBreakdown:
    """Costs of a batch: total (K,), per term name (K,) (stage summed over steps + terminal),
    and the chance constraint's risk evaluation and stage cost (K, T) when it ran."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    risk: RiskResult | None = None
    chance_stage: torch.Tensor | None = None


def total_cost(terms: list[CostTerm], batch: RolloutBatch) -> CostBreakdown:
    """Every term's cost of the batch and their sum."""
    K = batch.states.shape[0]
    total = torch.zeros(K, dtype=batch.states.dtype, device=batch.states.device)
    per: dict[str, torch.Tensor] = {}
    out = CostBreakdown(total, per)
    for term in terms:
        c = term.evaluate(batch)
        part: torch.Tensor | None = None
        if c.stage is not None:
            part = c.stage.sum(-1)
        if c.terminal is not None:
            part = c.terminal if part is None else part + c.terminal
        if part is not None:
            per[term.name] = per[term.name] + part if term.name in per else part
            total = total + part
        if c.risk is not None:
            out.risk, out.chance_stage = c.risk, c.stage
    out.total = total
    return out
